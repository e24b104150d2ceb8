"""A stand-in for the SO-101's servo bus: a pseudo-terminal whose far side answers the STS3215
protocol as six servos would, their motion given by a pluggable ``ServoPlant``.

``protocol``: the packets' framing; ``plant``: ``ServoPlant`` and ``FirstOrderPlant``;
``memory``: one servo's memory table; ``faults``: what a test makes a servo do wrong;
``bus_model``: the servos on one bus answering packets; ``server``: the pty and its thread
(``start_stand_in``); ``sim_plant``: ``SimServoPlant``, the MuJoCo SO-101 as the plant;
``sim_camera``: the sim's camera as a ``Camera``; ``sim_stand_in``: the stand-in backed by the sim
(``start_sim_stand_in``, ``So101StandInHardware``); ``__main__``: the command line
(``python -m lfp_baxter.drivers.so101.stand_in [--sim]``).
"""
