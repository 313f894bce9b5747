"""The fleet key: a shared secret that only the fleet's members hold, and the authenticator its messages carry.

A keyed fleet refuses what does not come from a member. The key is a file
that only its owner may read (a key readable by the group or by others is
refused in one line), at least MIN_KEY_BYTES bytes of secret (its text, stripped
of surrounding white space). Its id, the first KEY_ID_HEX hex digits of
SHA-256(secret), names it on the wire without revealing it.

The authenticator of a message of kind K (b"features", b"assignment", ...) whose
values are the float64 array v is

    tag = HMAC-SHA256(secret, K || 0x00 || v as little-endian float64 bytes), truncated to TAG_BYTES,

carried inside the message's own typed fields: for a Float64MultiArray, its
layout's first dimension label becomes "<label>#<key id>:<tag in hex>", so it
survives any bridge or relay that copies the message (bytes appended after the
CDR payload would not). The values hold the sender, its step or round, so the
tag binds them. A receiver refuses, counting each cause: a message without an
authenticator ("unsigned"), one of another key ("other fleet"), one whose tag
does not match ("forged"), and one a member sent before ("replayed",
ReplayWindow).
"""
from __future__ import annotations

import hashlib
import hmac
import os
import stat
from pathlib import Path

import numpy as np

KEY_ID_HEX = 8
TAG_BYTES = 16  # 128 bits of the HMAC
MIN_KEY_BYTES = 16
SEPARATOR = "#"
CAUSES = ("unsigned", "other fleet", "forged", "replayed")


class FleetKeyError(ValueError):
    """A key file that cannot be the fleet's key; str() says why in one line."""


class Refused(ValueError):
    """A message a keyed fleet does not act on; `cause` is one of CAUSES."""

    def __init__(self, cause: str, text: str):
        super().__init__(text)
        self.cause = cause


class FleetKey:
    """The fleet's shared secret (see the module docstring)."""

    def __init__(self, secret: bytes):
        if len(secret) < MIN_KEY_BYTES:
            raise FleetKeyError(f"a fleet key needs at least {MIN_KEY_BYTES} bytes of secret, this one has "
                                f"{len(secret)}")
        self._secret = bytes(secret)
        self.key_id = hashlib.sha256(self._secret).hexdigest()[:KEY_ID_HEX]

    @classmethod
    def load(cls, path: str | Path) -> "FleetKey":
        """The key in file `path`; FleetKeyError when it is missing, readable by others than its owner, or short."""
        path = Path(path)
        try:
            mode = os.stat(path).st_mode
        except OSError as error:
            raise FleetKeyError(f"{path}: cannot read the fleet key ({error.strerror})") from None
        if not stat.S_ISREG(mode):
            raise FleetKeyError(f"{path}: not a file")
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise FleetKeyError(f"{path}: the fleet key is readable by others than its owner (mode "
                                f"{stat.S_IMODE(mode):o}); chmod 600 {path}")
        try:
            secret = path.read_bytes().strip()
        except OSError as error:
            raise FleetKeyError(f"{path}: cannot read the fleet key ({error.strerror})") from None
        try:
            return cls(secret)
        except FleetKeyError as error:
            raise FleetKeyError(f"{path}: {error}") from None

    @classmethod
    def load_optional(cls, path: str | Path) -> "FleetKey | None":
        """The key in file `path` (as `load`), or None for '' (a node's `fleet_key` parameter unset: an open
        fleet)."""
        return cls.load(path) if path else None

    def tag(self, kind: bytes, values: np.ndarray) -> str:
        """The authenticator (hex) of a message of `kind` holding float64 `values`."""
        payload = kind + b"\x00" + np.ascontiguousarray(values, dtype="<f8").tobytes()
        return hmac.new(self._secret, payload, hashlib.sha256).digest()[:TAG_BYTES].hex()

    def label(self, kind: bytes, base: str, values: np.ndarray) -> str:
        """The dimension label that carries the authenticator: '<base>#<key id>:<tag>'."""
        return f"{base}{SEPARATOR}{self.key_id}:{self.tag(kind, values)}"

    def check(self, kind: bytes, label: str, values: np.ndarray) -> None:
        """Raise Refused unless `label` carries this key's authenticator of `values`."""
        _, sep, signed = label.partition(SEPARATOR)
        key_id, colon, tag = signed.partition(":")
        if not sep or not colon:
            raise Refused("unsigned", f"{kind.decode()} message without the fleet's authenticator")
        if key_id != self.key_id:
            raise Refused("other fleet", f"{kind.decode()} message signed with another key ({key_id[:KEY_ID_HEX]!r})")
        if not hmac.compare_digest(tag.encode(), self.tag(kind, values).encode()):
            # bytes: compare_digest raises TypeError on a str with non-ASCII characters (a damaged label)
            raise Refused("forged", f"{kind.decode()} message whose authenticator does not match")


class ReplayWindow:
    """Per sender, the newest counter accepted (a tuple that grows with every message a member sends: its step,
    layer and hop, or its round). A counter below it is a replay; one equal to it is a repeat (the runtime sends
    copies of each message over lossy links) and is taken for `repeat_s` after the counter was first accepted,
    so a dead robot's last message, replayed, does not keep it alive. `behind` counters are let through for
    reordering (best-effort links)."""

    def __init__(self, repeat_s: float = 0.5, behind: int = 0):
        self.repeat_s, self.behind = repeat_s, behind
        self._newest: dict[int, tuple[tuple, float]] = {}

    def check(self, sender: int, counter: tuple, now: float) -> bool:
        """Refused("replayed") when `counter` of `sender` at wall time `now` (s) is old; True when it is newer than
        any taken (admit records it), False for a repeat or a reordered one. Nothing is recorded: a counter read
        before its authenticator is checked can be refused early, never trusted."""
        newest = self._newest.get(sender)
        if newest is None or counter > newest[0]:
            return True
        if counter == newest[0] and now - newest[1] <= self.repeat_s:
            return False
        if counter < newest[0] and self.behind and counter[0] >= newest[0][0] - self.behind:
            return False
        raise Refused("replayed", f"message of robot_{sender} replayed (counter {counter}, newest {newest[0]})")

    def admit(self, sender: int, counter: tuple, now: float) -> None:
        """`check`, then record `counter` of an authenticated message of `sender` when it is the newest."""
        if self.check(sender, counter, now):
            self._newest[sender] = (counter, now)
