"""Reading raw files that may be gzip-compressed: the head, the whole content, or text in chunks.

Every text format (candump -L, NMEA, Leaf Spy, TUM) arrives plain or gzipped; the gzip magic
decides, never the file name. Three ways to read, because three callers need different things:

- :func:`read_head`: the first bytes of the content, for recognising a file. Tolerates a cut or
  damaged stream (a recogniser must never raise), so a damaged gzip gives what inflated or nothing.
- :func:`read_bytes`: the whole content, for the small files of decoded-sample formats; a truncated
  or damaged gzip raises (``EOFError``, ``OSError``) and the reader reports it.
- :func:`iter_text_chunks`: text in pieces ending on a line break, for logs of a whole day at bus
  rate (bounded memory); a truncated stream ends with a flag instead of an exception, so what came
  before it is kept.
- :func:`iter_line_views`: the same pieces without copying the bulk of the text (the fast path):
  views into each inflated piece, plus the small piece joining the line cut between two of them.

The chunked reader inflates with ISA-L (``isal``, installed with asammdf) when it is there, about
three times faster than zlib, optionally in a helper thread so that inflating overlaps the parse
(both release the GIL). The head and whole-file readers use the standard library: they read little,
and their error behaviour (which exceptions, which messages) is what the readers' issues quote.
"""

from __future__ import annotations

import gzip
import queue
import threading
import zlib
from collections.abc import Iterator
from pathlib import Path

try:  # ISA-L inflate: same stream format as zlib, ~3x the speed
    from isal import isal_zlib as inflate
except ImportError:  # pragma: no cover - isal comes with asammdf, a project dependency
    inflate = zlib  # type: ignore[assignment]

GZIP_MAGIC = b"\x1f\x8b"
CHUNK_BYTES = 1 << 20  # decompressed text per parse step: its word arrays stay in the CPU caches
# The fast path's pieces are larger: each piece costs the inflate thread a few hand-overs of the GIL
# with the parsing thread, and the compiled scan does not care how long its buffer is.
VIEW_CHUNK_BYTES = 4 << 20
HEAD_BYTES = 65536
_GZIP_WBITS = 47  # gzip or zlib header, detected by zlib itself


def read_head(path: Path, n: int = HEAD_BYTES) -> bytes:
    """The first ``n`` bytes of a file's content, gunzipped if needed (tolerates truncation).

    A gzip stream that is damaged within its first ``n`` bytes gives ``b""``. Raises ``OSError``
    when the file cannot be opened.
    """
    with open(path, "rb") as fh:
        raw = fh.read(n)
    if raw[:2] == GZIP_MAGIC:
        try:
            return zlib.decompressobj(wbits=_GZIP_WBITS).decompress(raw, n)
        except zlib.error:
            return b""
    return raw


def read_bytes(path: Path) -> bytes:
    """Whole file content, gunzipped when it starts with the gzip magic (every member).

    Raises ``OSError`` (``gzip.BadGzipFile`` among them), ``EOFError`` for a cut stream and
    ``zlib.error`` for damaged data.
    """
    raw = Path(path).read_bytes()
    return gzip.decompress(raw) if raw[:2] == GZIP_MAGIC else raw


def _decompressed(path: Path, chunk_bytes: int) -> Iterator[tuple[bytes, bool]]:
    """Raw decompressed (or plain) pieces of a file; the last item is (b"", True) if truncated."""
    with open(path, "rb") as fh:
        magic = fh.read(2)
        fh.seek(0)
        if magic != GZIP_MAGIC:
            while raw := fh.read(chunk_bytes):
                yield raw, False
            return
        dec = inflate.decompressobj(wbits=_GZIP_WBITS)
        # compressed input is ~5x smaller than its text: read a quarter chunk at a time
        while raw := fh.read(chunk_bytes // 4):
            try:
                text = dec.decompress(raw)
                while dec.eof and dec.unused_data:  # concatenated gzip members
                    nxt = dec.unused_data
                    dec = inflate.decompressobj(wbits=_GZIP_WBITS)
                    text += dec.decompress(nxt)
            except (zlib.error, inflate.error):
                yield b"", True
                return
            yield text, False
        if not dec.eof:
            yield b"", True


def _prefetch(items: Iterator[tuple[bytes, bool]], depth: int = 2) -> Iterator[tuple[bytes, bool]]:
    """Run ``items`` in a helper thread, ``depth`` items ahead: decompression overlaps the parse."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()
    done = object()

    def work() -> None:
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        q.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(done)
        except BaseException as exc:  # handed to the consumer, raised there
            q.put(exc)

    t = threading.Thread(target=work, name="textio-inflate", daemon=True)
    t.start()
    try:
        while True:
            item = q.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()  # the consumer stopped early: let the worker finish
        while t.is_alive():
            try:
                q.get_nowait()
            except queue.Empty:
                t.join(0.05)


def _texts(path: Path, chunk_bytes: int, threaded: bool) -> Iterator[bytes | None]:
    """The raw pieces of :func:`_decompressed`, then one None if the stream is truncated."""
    pieces = _decompressed(path, chunk_bytes)
    for text, truncated in _prefetch(pieces) if threaded else pieces:
        if truncated:
            yield None
            return
        yield text


def iter_text_chunks(
    path: Path, chunk_bytes: int | None = None, threaded: bool = False
) -> Iterator[tuple[bytes, bool]]:
    """Decompressed text in pieces that end on a line break; yields (chunk, truncated_flag).

    A truncated gzip yields what decompressed cleanly and then a final (b"", True); the partial
    last line of a truncated stream is dropped (it is cut, not a frame). ``threaded`` decompresses
    in a helper thread. ``chunk_bytes`` defaults to :data:`CHUNK_BYTES` (read at call time).
    """
    rest = b""
    for text in _texts(path, chunk_bytes or CHUNK_BYTES, threaded):
        if text is None:
            yield b"", True
            return
        buf = rest + text if rest else text
        cut = buf.rfind(b"\n") + 1
        rest = buf[cut:]
        if cut:
            yield (buf[:cut] if cut < len(buf) else buf), False
    if rest:
        yield rest + b"\n", False


def iter_line_views(
    path: Path, chunk_bytes: int | None = None, threaded: bool = False
) -> Iterator[tuple[bytes | memoryview, bool]]:
    """:func:`iter_text_chunks`' lines, in pieces that may be views (no copy of the bulk).

    Joining the cut line to the next piece and slicing at the last newline copies every byte twice,
    which cost the fast path as much as its whole decode. Here each inflated piece gives two items:
    the line cut at its start (the previous piece's rest joined to this piece's first line, one
    line of bytes) and a ``memoryview`` of the piece from its second line to its last newline. The
    concatenation of the items is the same text as :func:`iter_text_chunks` gives, and every item
    ends on a line break; truncation is flagged the same way.
    """
    rest = b""
    for text in _texts(path, chunk_bytes or VIEW_CHUNK_BYTES, threaded):
        if text is None:
            yield b"", True
            return
        first = text.find(b"\n") + 1
        if not first:  # no line ends in this piece: it all belongs to the cut line
            rest += text
            continue
        start = 0
        if rest:
            yield rest + text[:first], False
            start = first
        last = text.rfind(b"\n") + 1
        if last > start:
            yield memoryview(text)[start:last], False
        rest = text[last:]
    if rest:
        yield rest + b"\n", False
