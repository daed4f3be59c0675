"""``ctc demo``: a whole simulated CTC campaign, recorded, processed and scored, in one command.

The demo is command-line-layer code: it is the one place besides ``ctc/cli`` that knows the rig is
simulated (it starts the simulator, hands the sequencer a simulated operator, and scores the
reconstructions against the simulator's true flame).
"""
