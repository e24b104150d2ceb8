"""The fault-injection suite's parts (``bench/fault_suite.py`` runs them; ``bench/soak.py`` too).

``link_proxy``: a TCP proxy whose link is cut and restored; ``logged_process``: a child process
whose every output line is kept with the wall time it came; ``process_stats``: a process's
threads, open files, children and memory; ``chain``: the ROS chain and the sim chain, each of
its processes started, killed, stopped and started again; ``scenarios``: the faults; ``inject``:
one fault landed mid-carry and ended; ``judge``: what an evaluation under a fault recorded.
"""
