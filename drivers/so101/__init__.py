"""The SO-101 over its real servo bus: six Feetech STS3215 servos on one half-duplex UART.

``sts3215``: the servo's memory table; ``servo_bus``: ``ServoBus``, the client over the vendor's
SDK (``scservo_sdk``, the ``so101`` extra); ``bus_faults``: what a servo's failure raises;
``calibration``: joint radians <-> ticks and the calibration file; ``calibration_recording``:
recording one with a person at the arm; ``goal_stream``: a trajectory as servo goals at a fixed
rate; ``hardware``: ``So101Hardware``, the SO-101 as a ``drivers.hardware.Hardware``; ``serve``:
the hardware ``lfp bridge --backend so101`` serves; ``stand_in/``: a servo bus on a
pseudo-terminal (its ``sim_*`` modules: the MuJoCo SO-101 behind it). See docs/so101.md. Nothing
here imports torch or pinocchio, and MuJoCo only in the stand-in's ``sim_*`` modules.
"""
