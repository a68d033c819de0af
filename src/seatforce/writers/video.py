"""Writing video files: the live session's recording (MJPG in AVI)."""
from __future__ import annotations

from pathlib import Path



class MjpegAviWriter:
    """A Motion-JPEG AVI written frame by frame, each frame on disk as soon as
    it is written (one ``os.write`` per frame), so a process killed mid-session
    leaves a file OpenCV reads up to the last frame written; :meth:`close`
    adds the sizes and the index.  (OpenCV's own writer buffers 256 KiB and
    leaves an empty file when killed early.)

    Parameters
    ----------
    path : the .avi to create; fps : frames per second; size : (width, height)
    in pixels; quality : JPEG quality 1-100.
    """

    def __init__(self, path, fps: float, size: tuple[int, int], *, quality: int = 90):
        import os
        import struct
        self._os, self._st = os, struct
        self.path = Path(path)
        self.w, self.h = int(size[0]), int(size[1])
        self.quality = int(quality)
        rate, scale = (int(round(fps)), 1) if abs(fps - round(fps)) < 1e-6 else (int(round(fps * 1000)), 1000)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        p = struct.pack
        avih = p("<14I", int(round(1e6 / fps)), 0, 0, 0x10, 0, 0, 1, 0, self.w, self.h, 0, 0, 0, 0)
        strh = p("<4s4sIHHIIIIIIII4h", b"vids", b"MJPG", 0, 0, 0, 0, scale, rate, 0, 0, 0, 0xFFFFFFFF, 0,
                 0, 0, self.w, self.h)
        strf = p("<IiiHH4sIiiII", 40, self.w, self.h, 1, 24, b"MJPG", self.w * self.h * 3, 0, 0, 0, 0)
        strl = self._list(b"strl", self._chunk(b"strh", strh) + self._chunk(b"strf", strf))
        hdrl = self._list(b"hdrl", self._chunk(b"avih", avih) + strl)
        # sizes of RIFF and movi stay 0 until close: readers then read to the end of the file
        head = b"RIFF" + p("<I", 0) + b"AVI " + hdrl + b"LIST" + p("<I", 0) + b"movi"
        self._movi_at = len(head) - 4          # offset of 'movi', the index's origin
        self._total_off = len(head) - 8        # offset of the movi LIST's size
        self._pos = len(head)
        self._index = []
        os.write(self._fd, head)
        self.frames = 0

    def _chunk(self, fcc: bytes, data: bytes) -> bytes:
        pad = b"\0" if len(data) % 2 else b""
        return fcc + self._st.pack("<I", len(data)) + data + pad

    def _list(self, kind: bytes, body: bytes) -> bytes:
        return b"LIST" + self._st.pack("<I", len(body) + 4) + kind + body

    def write(self, frame_bgr) -> None:
        """Append one BGR frame (height x width x 3, uint8)."""
        import cv2
        ok, jpg = cv2.imencode(".jpg", frame_bgr, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if not ok:
            raise ValueError("JPEG encoding failed")
        self.write_jpeg(jpg.tobytes())

    def write_jpeg(self, jpg: bytes) -> None:
        """Append one frame already encoded as JPEG."""
        data = self._chunk(b"00dc", jpg)
        self._os.write(self._fd, data)
        self._index.append((self._pos - self._movi_at, len(jpg)))
        self._pos += len(data)
        self.frames += 1

    def close(self) -> None:
        """Write the index and the sizes (a file not closed stays readable without them)."""
        if self._fd is None:
            return
        os, p = self._os, self._st.pack
        idx = b"".join(b"00dc" + p("<III", 0x10, off, size) for off, size in self._index)
        os.write(self._fd, self._chunk(b"idx1", idx))
        end = self._pos + 8 + len(idx)
        os.pwrite(self._fd, p("<I", end - 8), 4)
        os.pwrite(self._fd, p("<I", self._pos - self._total_off - 4), self._total_off)
        os.pwrite(self._fd, p("<I", self.frames), 32 + 16)        # avih dwTotalFrames
        os.pwrite(self._fd, p("<I", self.frames), self._strh_length_at())
        os.close(self._fd)
        self._fd = None

    @staticmethod
    def _strh_length_at() -> int:
        # RIFF hdr 12 + LIST hdrl 12 + avih 8 + 56 + LIST strl 12 + strh 8, then dwLength at byte 32 of strh
        return 12 + 12 + 8 + 56 + 12 + 8 + 32
