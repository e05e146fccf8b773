"""Rollouts to MCAP (Foxglove-compatible) and back: :class:`EpisodeWriter`, :func:`read_recording`."""

from fcg.record.mcap_io import (
    Episode,
    EpisodeWriter,
    Recording,
    RecordingTruncatedWarning,
    read_episodes,
    read_recording,
)

__all__ = [
    "Episode",
    "EpisodeWriter",
    "Recording",
    "RecordingTruncatedWarning",
    "read_episodes",
    "read_recording",
]
