"""Wire layer: msg_schemas loader, Float64MultiArray codecs, QoS, drop counting.

Never imports rclpy (except rclpy.qos lazily, in QosSpec.to_rclpy);
ROS message packages are imported lazily inside the functions that need them.
"""
from .drops import DropCounter
from .errors import CAUSES, SchemaError, WireError
from .qos import QosSpec
from .schema import (Segment, TopicSchema, import_interface, load_schema, read_schema, schema_dir,
                     schema_names)
from .status import decode_status, encode_status, node_status
from .weights import decode_weights, encode_weights

__all__ = ["CAUSES", "DropCounter", "QosSpec", "SchemaError", "Segment", "TopicSchema",
           "WireError", "decode_status", "decode_weights", "encode_status", "encode_weights",
           "import_interface", "load_schema", "node_status", "read_schema", "schema_dir",
           "schema_names"]
