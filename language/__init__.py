"""What the robot and the person talk about: the object vocabulary and the utterance parser.

Neutral and pure Python: the simulated world, the speech recogniser's grammar, perception,
the dialogue behaviours and the benchmarks all take their words from here.
"""
