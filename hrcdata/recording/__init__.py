"""Recording I/O: rosbag2-compatible MCAP writer and readers.

- `EpisodeWriter` / `write_episode`: SimTicks -> one MCAP file (ROS 2 CDR), atomically.
- `Recording` / `iter_synced_frames`: any ROS 2 MCAP with RGB-D topics -> SyncedFrames,
  lazily, plus /tf_static, /tf, /joint_states and /groundtruth/* streams.
- `record_episodes`: a batch of simulated episodes, in parallel, with progress (cells
  come from `hrcdata.sim.cells.CellFactory`).
"""

from hrcdata.recording.batch import BatchResult, EpisodeResult, episode_seeds, record_episodes
from hrcdata.recording.reader import GroundTruth, JointStates, Recording, TimedTransforms, iter_synced_frames
from hrcdata.frames import CameraTopics
from hrcdata.recording.writer import EpisodeWriter, RecordingStats, write_episode

__all__ = [
    "BatchResult", "CameraTopics", "EpisodeResult", "EpisodeWriter", "GroundTruth", "JointStates", "Recording",
    "RecordingStats", "TimedTransforms", "episode_seeds", "iter_synced_frames",
    "record_episodes", "write_episode",
]
