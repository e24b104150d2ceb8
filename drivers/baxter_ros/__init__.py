"""Baxter over ROS 1: the robot's hardware interface for the bridge (``hardware.BaxterRosHardware``),
the message types Baxter speaks (``messages``) and their conversions (``conversions``), the topics
(``topics``), and a stand-in for the robot on a real ROS master (``stand_in/``: the MuJoCo
simulation behind Baxter's own topics, and the bridge's side of its extras)."""
