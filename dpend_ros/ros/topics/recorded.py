"""
The topics a bag records and a replay publishes: each name with its message type.

Relative names follow the recorder's (and the replay's) namespace, as the sim's do.
"""

from diagnostic_msgs.msg import DiagnosticArray
from dpend_ros.ros.topics import diagnostics, effort, ghost_states, markers, phase_state
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from visualization_msgs.msg import MarkerArray

#: Every topic of dpend_sim that a bag can hold: {name: (message class, type name)}.
TYPES = {
    'joint_states': (JointState, 'sensor_msgs/msg/JointState'),
    phase_state.TOPIC: (Float64MultiArray, 'std_msgs/msg/Float64MultiArray'),
    'hamiltonian': (Float64, 'std_msgs/msg/Float64'),
    effort.TOPIC: (Float64MultiArray, 'std_msgs/msg/Float64MultiArray'),
    ghost_states.TOPIC: (Float64MultiArray, 'std_msgs/msg/Float64MultiArray'),
    diagnostics.TOPIC: (DiagnosticArray, 'diagnostic_msgs/msg/DiagnosticArray'),
    '/clock': (Clock, 'rosgraph_msgs/msg/Clock'),
    markers.TOPIC: (MarkerArray, 'visualization_msgs/msg/MarkerArray'),
}
#: What the recorder's bag holds by default: all but the markers, which a replay
#: rebuilds from phase_state.
DEFAULT = ('joint_states', phase_state.TOPIC, 'hamiltonian', effort.TOPIC,
           ghost_states.TOPIC, diagnostics.TOPIC, '/clock')
