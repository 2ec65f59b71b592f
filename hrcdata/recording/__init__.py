"""Recording I/O: rosbag2-compatible MCAP writer and readers.

- `EpisodeWriter` / `write_episode`: SimTicks -> one MCAP file (ROS 2 CDR), atomically.
- `Recording` / `iter_synced_frames`: MCAP files, rosbag2 directories (split,
  compressed, MCAP or sqlite3) and ROS 1 bags with RGB-D topics -> SyncedFrames, lazily,
  depth registered to colour, plus /tf_static, /tf, /joint_states and /groundtruth/*.
- `summarise` / `RecordingInfo`: what `hrcdata record info` reports, from a full read.
- `record_episodes`: a batch of simulated episodes, in parallel, with progress (cells
  come from `hrcdata.sim.cells.CellFactory`), listed in the folder's manifest.
"""

from hrcdata.recording.batch import BatchResult, EpisodeResult, episode_seeds, record_episodes
from hrcdata.recording.reader import GroundTruth, JointStates, Recording, TimedTransforms, iter_synced_frames
from hrcdata.recording.info import RecordingInfo, summarise
from hrcdata.frames import CameraTopics
from hrcdata.recording.writer import EpisodeWriter, RecordingStats, write_episode

__all__ = [
    "BatchResult", "CameraTopics", "EpisodeResult", "EpisodeWriter", "GroundTruth", "JointStates", "Recording",
    "RecordingInfo", "RecordingStats", "TimedTransforms", "episode_seeds", "iter_synced_frames",
    "record_episodes", "summarise", "write_episode",
]
