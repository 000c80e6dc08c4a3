"""The recording format: MCAP files described in recordings/README.md.

`SequenceWriter` writes one, `SequenceReader` reads one with random access and streaming,
`recover` rebuilds a truncated one, `summarize` computes what `inspector info` prints.
"""

from __future__ import annotations

from .info import RecordingInfo as RecordingInfo
from .info import ViconGap as ViconGap
from .info import format_info as format_info
from .info import summarize as summarize
from .messages import AnnotationSet as AnnotationSet
from .messages import Circle as Circle
from .messages import PointSet as PointSet
from .messages import Polyline as Polyline
from .messages import Text as Text
from .reader import Frame as Frame
from .reader import FrameNotFoundError as FrameNotFoundError
from .reader import SequenceReader as SequenceReader
from .reader import TopicInfo as TopicInfo
from .records import CameraLabel as CameraLabel
from .records import Detection as Detection
from .records import FrameLabel as FrameLabel
from .records import PredictionFrame as PredictionFrame
from .recover import RecoveryReport as RecoveryReport
from .recover import recover as recover
from .registry import JsonSchema as JsonSchema
from .registry import schema_for_topic as schema_for_topic
from .schema import FORMAT_VERSION as FORMAT_VERSION
from .schema import KINDS as KINDS
from .writer import SequenceWriter as SequenceWriter
