"""Integration tests: the learning side driving the hardware side (a policy through a simulated,
bridged or ROS-served robot, the CLI end to end). Each is marked ``integration``
(tests/conftest.py): ``pytest -m integration`` runs only these, ``-m "not integration"`` the rest."""
