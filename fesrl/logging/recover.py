"""``fesrl recover``: turn the MCAP file of a killed writer into a complete one that any MCAP reader opens.

A writer killed before ``finish()`` leaves a file without summary and footer: ``mcap.reader.make_reader`` (and
Foxglove) refuse it, while a streaming reader gets every message of the finished chunks. ``recover_file`` streams
those records (header, schemas, channels, messages, metadata, attachments, in file order) into a new file, checks that
``make_reader`` reads back every message, then swaps it in atomically. Nothing is lost: the original bytes stay
beside it as ``<name>.mcap.partial`` (hard link, or a copy where links are not possible; ``.partial.1``, ... if that
name is taken). What the original holds after its last finished chunk is the record being written when the process
died, cut short; no reader can decode it, and it stays in the ``.partial`` file.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from fesrl.logging.mcap_read import TRUNCATION_ERRORS, EpisodeLogError
from fesrl.run_lock import unused

PARTIAL_SUFFIX = ".partial"
_TMP_SUFFIX = ".recovering"


@dataclass(frozen=True)
class Recovery:
    """What ``recover_file`` did to one file.

    Attributes:
        path: the MCAP file (complete afterwards).
        recovered: False when it was complete already (left untouched).
        messages: messages in the complete file.
        partial: where the original bytes were kept, when recovered.
    """

    path: Path
    recovered: bool
    messages: int
    partial: Path | None = None

    def describe(self) -> str:
        if not self.recovered:
            return f"{self.path}: complete, {self.messages} messages, left as it was"
        return f"{self.path}: recovered {self.messages} messages (original kept as {self.partial})"


def is_complete(path: Path) -> bool:
    """Whether ``path`` is an MCAP file with summary and footer (what ``make_reader`` needs)."""
    if os.path.getsize(path) < 2 * len(MCAP0_MAGIC):
        return False
    with open(path, "rb") as f:
        head = f.read(len(MCAP0_MAGIC))
        f.seek(-len(MCAP0_MAGIC), os.SEEK_END)
        if head != MCAP0_MAGIC or f.read() != MCAP0_MAGIC:
            return False
        f.seek(0)
        try:
            return make_reader(f).get_summary() is not None
        except TRUNCATION_ERRORS:
            return False


def _records(path: Path) -> Iterator[object]:
    """The records of ``path`` in file order, up to the first one that is cut short or fails its CRC."""
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        with contextlib.suppress(*TRUNCATION_ERRORS):
            yield from reader.records


def _copy_records(source: Path, target: Path) -> int:
    """Write the readable records of ``source`` as a complete MCAP file ``target``; the number of messages."""
    schema_ids: dict[int, int] = {0: 0}
    channel_ids: dict[int, int] = {}
    messages = 0
    with open(target, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        started = False
        for record in _records(source):
            if isinstance(record, Header) and not started:
                writer.start(profile=record.profile, library=record.library)
                started = True
                continue
            if not started:
                writer.start()
                started = True
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel) and record.id not in channel_ids:
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0), dict(record.metadata)
                )
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                writer.add_message(
                    channel_ids[record.channel_id], record.log_time, record.data, record.publish_time, record.sequence
                )
                messages += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Attachment):
                writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
        if not started:
            raise EpisodeLogError(f"{source}: no readable MCAP header")
        writer.finish()
        out.flush()
        os.fsync(out.fileno())
    return messages


def _free_name(path: Path) -> Path:
    candidate = path.with_name(path.name + PARTIAL_SUFFIX)
    n = 0
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.name}{PARTIAL_SUFFIX}.{n}")
    return candidate


def _keep_original(path: Path) -> Path:
    """A second name for the original bytes (a hard link: no copy, same inode), which the swap then leaves alone."""
    partial = _free_name(path)
    try:
        os.link(path, partial)
    except OSError:
        shutil.copy2(path, partial)
    return partial


def recover_file(path: str | os.PathLike[str]) -> Recovery:
    """Make ``path`` a complete MCAP file holding every message of its finished chunks; see the module docstring.

    Raises:
        EpisodeLogError: not an MCAP file, or the rewritten file does not read back.
        fesrl.run_lock.RunDirectoryBusy: a live fesrl process works in the file's run directory.
    """
    path = Path(path)
    with open(path, "rb") as f:
        if f.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
            raise EpisodeLogError(f"{path} is not an MCAP file (bad or missing magic bytes)")
    with unused(path):
        if is_complete(path):
            with open(path, "rb") as f:
                count = sum(1 for _ in make_reader(f).iter_messages(log_time_order=False))
            return Recovery(path, recovered=False, messages=count)
        tmp = path.with_name(f".{path.name}{_TMP_SUFFIX}")
        try:
            messages = _copy_records(path, tmp)
            with open(tmp, "rb") as f:
                read_back = sum(1 for _ in make_reader(f).iter_messages(log_time_order=False))
            if read_back != messages:
                raise EpisodeLogError(f"{path}: rewrote {messages} messages but {read_back} read back")
            partial = _keep_original(path)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        with contextlib.suppress(OSError):  # the rename reaches the disk with the directory entry
            dir_fd = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
    return Recovery(path, recovered=True, messages=messages, partial=partial)


def mcap_files(target: Path) -> list[Path]:
    """``target`` itself, or every ``*.mcap`` below the directory ``target`` (sorted)."""
    if target.is_dir():
        return sorted(p for p in target.rglob("*.mcap") if p.is_file())
    return [target]
