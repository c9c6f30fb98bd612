"""Writing episode bags: the entry points, by where they live.

* :class:`RunRecorder` (``bags.router``): a live message stream -> one bag per episode.
* :class:`EpisodeBag`, :func:`write_bag` (``bags.bagfile``): one rosbag2/MCAP bag on disk.
* :func:`recover` (``bags.recovery``): rebuild an interrupted bag from its .mcap.
"""
from .bagfile import EpisodeBag, FlushUnsupported, write_bag
from .recovery import recover
from .router import RunRecorder

__all__ = ["EpisodeBag", "FlushUnsupported", "RunRecorder", "recover", "write_bag"]
