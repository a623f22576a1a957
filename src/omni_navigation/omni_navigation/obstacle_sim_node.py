"""`obstacle_sim` node: a simulated front range sensor that sees placed round obstacles.

Subscribes the simulator's true pose (/firmware_sim/true_odom) and publishes sensor_msgs/Range
(REP-117: +inf = nothing in range) on ``range_topic``. Obstacles are placed and cleared with
the std_srvs/SetBool service ~/place (true = place, false = clear) or the live parameter
``active``. Stand-in until firmware_sim's ultrasonic model includes obstacles.
"""
import math
import sys

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import Range
from std_srvs.srv import SetBool

from omni_common.params import ParameterError, ParamSpec, declare_parameters, run_node
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
from omni_navigation.messages import planar_pose, MessageError
from omni_navigation.virtual_obstacles import cone_range_to_discs

PARAMETERS = [
    ParamSpec('obstacles', [1.0, 0.6, 0.1], 'obstacle discs in map: x, y, radius per obstacle (m)', -1000.0, 1000.0),
    ParamSpec('active', False, 'obstacles present', read_only=False),
    ParamSpec('truth_topic', '/firmware_sim/true_odom', 'true robot pose in map (nav_msgs/Odometry)'),
    ParamSpec('range_topic', '/obstacle_sim/range_front', 'simulated range output (sensor_msgs/Range)'),
    ParamSpec('mount', [0.25, 0.0, 0.0], 'sensor pose in base_link: x (m), y (m), yaw (rad)', -10.0, 10.0),
    ParamSpec('field_of_view', 0.5, 'sensor cone full angle (rad)', 0.01, 3.14),
    ParamSpec('min_range', 0.02, 'sensor minimum range (m)', 0.0, 10.0),
    ParamSpec('max_range', 4.0, 'sensor maximum range (m)', 0.05, 60.0),
    ParamSpec('rate', 10.0, 'measurement rate (Hz)', 0.5, 200.0),
]


class ObstacleSimNode(Node):
    def __init__(self):
        super().__init__('obstacle_sim')
        self.prm = prm = declare_parameters(self, PARAMETERS)
        if len(prm.obstacles) % 3:
            raise ParameterError("parameter 'obstacles' must hold x, y, radius per obstacle")
        if len(prm.mount) != 3:
            raise ParameterError("parameter 'mount' must be [x, y, yaw]")
        self.active = prm.active
        self.pose = None
        self.pub = self.create_publisher(Range, prm.range_topic, SENSOR_QOS)
        self.create_subscription(Odometry, prm.truth_topic, self.on_truth, RELIABLE_QOS)
        self.create_service(SetBool, '~/place', self.on_place)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_timer(1.0 / prm.rate, self.publish)

    def on_truth(self, msg):
        try:
            self.pose = planar_pose(msg.pose.pose)
        except MessageError as exc:
            self.get_logger().warning('true pose: %s' % exc, throttle_duration_sec=5.0)

    def on_place(self, request, response):
        self.active = bool(request.data)
        response.success, response.message = True, 'obstacles %s' % ('placed' if self.active else 'cleared')
        self.get_logger().info(response.message)
        return response

    def on_set_parameters(self, params):
        for param in params:
            if param.name == 'active':
                self.active = bool(param.value)
        return SetParametersResult(successful=True)

    def publish(self):
        if self.pose is None:
            return
        prm = self.prm
        distance = math.inf
        if self.active:
            distance = cone_range_to_discs(self.pose, prm.mount, prm.field_of_view,
                                           prm.obstacles, prm.max_range)
        msg = Range(radiation_type=Range.ULTRASOUND, field_of_view=prm.field_of_view,
                    min_range=prm.min_range, max_range=prm.max_range)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = 'range_front_link'
        msg.range = float(distance) if distance >= prm.min_range else -math.inf
        self.pub.publish(msg)


def main(args=None):
    return run_node(ObstacleSimNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
