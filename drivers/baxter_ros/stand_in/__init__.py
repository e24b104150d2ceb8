"""A Baxter on a real ROS master, played by the MuJoCo simulation: ``lfp baxter-sim``.

``node``: the ROS node (Baxter's topics and trajectory action, backed by the simulation), with
the robot's enable and e-stop states in ``robot_state``; ``console``: the operator's console on
stdin (faults on demand, the operator's reset and enable); ``cli``: the command. ``extras``: the
bridge's side of what only the stand-in has (the puck reset, the empty table, faults on demand),
on the ``/baxter_stand_in`` topics (``lfp_baxter.drivers.baxter_ros.topics.SimTopics``).
"""
