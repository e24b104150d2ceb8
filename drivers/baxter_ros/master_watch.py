"""A ROS node that finds its master again after the master restarted.

rospy registers a node's publishers, subscribers and services with the master once, when each
is made: a ``rosmaster`` that is killed and started again knows none of them. The connections
already made between nodes go on (topics flow peer to peer), but no node can find another
anew: a stand-in restarted after the master never meets the bridge. ``MasterWatch`` asks the
master for its process id every ``period_s``; when it changed (or the master forgot this node),
it registers everything this process has again, as rospy did at the start, and hands each
subscription the publishers the master now names (rospy then connects to them).
"""

from __future__ import annotations

import logging
import threading
import xmlrpc.client

__all__ = ["MasterWatch"]

log = logging.getLogger("baxter_ros")


class MasterWatch:
    """``start(rospy)`` (the module, after ``init_node``) runs the watch on a daemon thread."""

    def __init__(self, period_s: float = 0.5) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        self.period_s = period_s
        self._rospy = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.registrations = 0  # times this node registered again with a restarted master

    def start(self, rospy) -> MasterWatch:
        self._rospy = rospy
        self._stop.clear()
        self._thread = threading.Thread(target=self._watch, name="ros-master-watch", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop watching (a no-op when not started)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _watch(self) -> None:
        import rosgraph  # ROS's, like rospy (the ros extra's)

        caller = self._rospy.get_name()
        master_pid = None
        while not self._stop.wait(self.period_s) and not self._rospy.is_shutdown():
            # A proxy per round: one whose master died keeps a dead connection.
            master = xmlrpc.client.ServerProxy(rosgraph.get_master_uri())
            try:
                code, _, pid = master.getPid(caller)
                known = code == 1 and master.lookupNode(caller, caller)[0] == 1
            except (OSError, xmlrpc.client.Error):
                continue  # the master is down: its successor is met on a later round
            if master_pid is None and known:
                master_pid = pid
            elif pid != master_pid or not known:
                try:
                    self._register(master, caller)
                except (OSError, xmlrpc.client.Error) as error:
                    log.warning("re-registering with the restarted ROS master failed (%s); trying again", error)
                    continue
                master_pid = pid
                self.registrations += 1
                log.warning("the ROS master restarted (pid %s): %s registered with it again", pid, caller)

    def _register(self, master, caller: str) -> None:
        from rospy.impl import registration  # rospy's registry of what this process offers

        uri = self._rospy.get_node_uri()
        topics, services = registration.get_topic_manager(), registration.get_service_manager()
        managers = [listener for listener in registration.get_registration_listeners().listeners
                    if isinstance(listener, registration.RegManager)]
        for name, data_type in topics.get_publications():
            master.registerPublisher(caller, name, data_type, uri)
        for name, data_type in topics.get_subscriptions():
            code, _, publishers = master.registerSubscriber(caller, name, data_type, uri)
            if code == 1:
                for manager in managers:
                    manager.publisher_update(name, publishers)
        for name, service_uri in services.get_services():
            master.registerService(caller, name, service_uri, uri)
