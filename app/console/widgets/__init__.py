"""The console's widgets: tree, robot panel, force plot, transcript, log, blackboard."""
