"""The workspace's QoS profiles, so every publisher and subscriber of a topic agrees."""
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Camera frames: a late frame is worthless, a blocked publisher is worse (REP-2003 sensor data).
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
# Derived estimates (tracks, poses): small, every one matters to the next stage. Also what an
# observer of a per-frame topic subscribes with (below).
RELIABLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
# Slowly changing state a late joiner must still get (camera info, mode, paths).
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

# The perception graph's per-frame messages between its nodes (detections, tracks, the trackers',
# the detector's and the localizer's per-frame statuses). A reliable volatile subscription that
# matches its publisher only after the first message went out never gets it (a fresh graph lost
# a tracker's first track to the localizer that way, and lockstep replay then waited for it):
# the publisher keeps its last messages for a subscription that matches late, and the nodes
# that must not miss one subscribe transient-local. The lifespan bounds that history: longer
# than Fast DDS's 3 s discovery announcement period (a lost discovery message is repaired
# within one period), short enough that a node started later (a restarted localizer) gets at
# most the last few seconds' messages (depth 10), not an old run's.
PER_FRAME_LIFESPAN = Duration(seconds=5)
PER_FRAME_PUBLISHER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                     reliability=ReliabilityPolicy.RELIABLE,
                                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                     lifespan=PER_FRAME_LIFESPAN)
# No lifespan here: a subscription's own lifespan also drops a message that waited longer in
# its queue (a busy node would lose frames). Observers that must not see frames from before
# they started (the lockstep gate, bag_eval, recorders, tests' probes) subscribe with
# RELIABLE_QOS: volatile, compatible with this publisher, no history.
PER_FRAME_SUBSCRIBER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                      reliability=ReliabilityPolicy.RELIABLE,
                                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
