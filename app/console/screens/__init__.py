"""The console's screens: live, replay, and the modal dialogs."""
