"""Wire layer: msg_schemas loader, Float64MultiArray codecs, drop counting.

Never imports rclpy (except rclpy.qos lazily in TopicSchema.qos_profile);
ROS message packages are imported lazily inside the functions that need them.
"""
from .drops import DropCounter
from .errors import CAUSES, WireError
from .schema import Segment, TopicSchema, import_interface, load_schema, schema_dir, schema_names
from .status import decode_status, encode_status, node_status
from .weights import decode_weights, encode_weights

__all__ = ["CAUSES", "DropCounter", "Segment", "TopicSchema", "WireError", "decode_status",
           "decode_weights", "encode_status", "encode_weights", "import_interface",
           "load_schema", "node_status", "schema_dir", "schema_names"]
