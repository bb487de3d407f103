"""Proof of who sent a message.

Zenoh carries anything any session puts on a key, so every message that changes a
job's results carries a proof checked by its receiver:

- **Island messages** (reports, statuses, checkpoints) are signed with the secret of
  the island's *assignment*: a fresh 32-byte key the coordinator makes for each
  assignment and seals (libsodium sealed box, X25519) to the public key of the worker
  it chose, so only that worker can read it. The proof is HMAC-SHA256(secret, body).
- **Control messages** (cancel, stop) from the coordinator to an island are signed with
  the same assignment secret, so only the coordinator can stop an island.
- **Migrant batches** are signed with the *job key*, a secret of the job that every
  assignment of it carries (sealed the same way): only the job's islands can send them.
- **Assignments** from the coordinator to a worker are proven with HMAC under the
  workers' *enrolment key* (`ISLANDGP_ENROL_KEY`, which the operator gives the
  coordinator and the workers it starts), so a worker runs only islands its operator's
  coordinator gave it, and each assignment once. Where Zenoh authenticates every
  session the coordinator still proves them with the key its API token gives, for
  workers that hold it; a worker without a key relies on the router to keep strangers
  out.
- **Workers** sign their state and their answers to assignments with an Ed25519 key;
  a worker's id ends with the fingerprint of its public key, so nobody can speak for a
  worker id without its private key.

Every signed message travels as an `Envelope` (signer, body, proof); `open_envelope`
checks the proof and returns the body, or raises `TrustError` naming why not.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from typing import ClassVar

import nacl.exceptions
import nacl.public
import nacl.signing
from pydantic import Field

from islandgp.common.codec import MessageError
from islandgp.wire.messages import Message

SECRET_BYTES = 32
FINGERPRINT_CHARS = 16
JOB_SIGNER = "job"  # the signer of migrant batches
COORDINATOR_SIGNER = "coordinator"  # the signer of assignments
CREDENTIALS_ENV = "ISLANDGP_CREDENTIALS"  # a local island's credentials (see Credentials)


class TrustError(MessageError):
    """A message without a valid proof (unsigned, wrong key, tampered, wrong signer)."""

    def __init__(self, reason: str, detail: str = ""):
        self.reason = reason  # a short counter label: unsigned, bad_proof, signer, ...
        super().__init__(f"{reason}: {detail}" if detail else reason)


class Envelope(Message):
    """A message body with its proof: an HMAC (assignments, jobs) or an Ed25519
    signature (workers)."""

    TYPE: ClassVar[str] = "envelope"
    signer: str = Field(max_length=200)
    body: bytes
    proof: bytes = Field(max_length=128)


def new_secret() -> bytes:
    return secrets.token_bytes(SECRET_BYTES)


def new_id() -> str:
    return secrets.token_hex(8)


def _hmac(key: bytes, signer: str, body: bytes) -> bytes:
    return hmac.new(key, signer.encode() + b"\0" + body, hashlib.sha256).digest()


def seal_hmac(key: bytes, signer: str, body: bytes) -> bytes:
    """The envelope of `body`, proven with HMAC under `key` (signer: who holds the key)."""
    return Envelope(signer=signer, body=body, proof=_hmac(key, signer, body)).encode()


def open_hmac(blob: bytes, keys: dict[str, bytes], max_bytes: int | None = None) -> Envelope:
    """Check an HMAC envelope against the key of its signer (`keys`: signer -> key)."""
    env = _envelope(blob, max_bytes)
    key = keys.get(env.signer)
    if key is None:
        raise TrustError("signer", f"no key for signer {env.signer!r}")
    if not hmac.compare_digest(env.proof, _hmac(key, env.signer, env.body)):
        raise TrustError("bad_proof", f"the proof of {env.signer!r} does not verify")
    return env


def _envelope(blob: bytes, max_bytes: int | None) -> Envelope:
    try:
        return Envelope.decode(blob, max_bytes) if max_bytes else Envelope.decode(blob)
    except MessageError as exc:
        raise TrustError("unsigned", str(exc)) from None


def peek_signer(blob: bytes) -> str:
    """The claimed signer of an envelope (not yet checked)."""
    return _envelope(blob, None).signer


# --- workers: Ed25519 identities -----------------------------------------------------------


def fingerprint(public_key: bytes) -> str:
    return hashlib.sha256(public_key).hexdigest()[:FINGERPRINT_CHARS]


class WorkerIdentity:
    """A worker's signing key; its id ends with the fingerprint of the public key."""

    def __init__(self, prefix: str):
        self.key = nacl.signing.SigningKey.generate()
        self.public_key = bytes(self.key.verify_key)
        self.id = f"{prefix}-{fingerprint(self.public_key)}"

    def sign(self, body: bytes) -> bytes:
        return Envelope(signer=self.id, body=body, proof=self.key.sign(body).signature).encode()

    def unseal(self, sealed: bytes) -> bytes:
        """Open a secret sealed to this worker's public key."""
        try:
            box = nacl.public.SealedBox(self.key.to_curve25519_private_key())
            return box.decrypt(sealed)
        except nacl.exceptions.CryptoError:
            raise TrustError("bad_seal", "a sealed secret this worker cannot open") from None


def worker_owns(worker: str, public_key: bytes) -> bool:
    """The worker id names this public key (its fingerprint is the id's last part)."""
    return len(public_key) == 32 and worker.rsplit("-", 1)[-1] == fingerprint(public_key)


def open_signed_by_worker(blob: bytes, public_key: bytes) -> Envelope:
    """Check an envelope a worker signed with the key whose public half is given."""
    env = _envelope(blob, None)
    if not worker_owns(env.signer, public_key):
        raise TrustError("signer", f"{env.signer!r} does not own that public key")
    try:
        nacl.signing.VerifyKey(public_key).verify(env.body, env.proof)
    except (nacl.exceptions.BadSignatureError, ValueError, TypeError):
        raise TrustError("bad_proof", f"the signature of {env.signer!r} does not verify") from None
    return env


def seal_assignment(body: bytes, enrol_key: bytes | None) -> bytes:
    """An assignment as the coordinator sends it: proven with HMAC under the workers'
    enrolment key (as it is where there is none)."""
    return body if enrol_key is None else seal_hmac(enrol_key, COORDINATOR_SIGNER, body)


def open_assignment(blob: bytes, enrol_key: bytes | None) -> bytes:
    """The body of an assignment a worker holding `enrol_key` may run; TrustError when
    the coordinator's proof is missing or wrong. A worker without a key cannot check a
    proof (Zenoh authenticates its sessions): it takes the body, proven or plain."""
    if enrol_key is None:
        try:
            return _envelope(blob, None).body
        except MessageError:
            return blob
    return open_hmac(blob, {COORDINATOR_SIGNER: enrol_key}).body


def seal_for(public_key: bytes, secret: bytes) -> bytes:
    """`secret` sealed so that only the holder of the worker key can read it."""
    box = nacl.public.SealedBox(nacl.signing.VerifyKey(public_key).to_curve25519_public_key())
    return bytes(box.encrypt(secret))


# --- enrolment: which workers the coordinator's operator started --------------------------

ENROL_ENV = "ISLANDGP_ENROL_KEY"  # a worker's enrolment key, in hex (never on a command line)


def enrol_key_from_token(token: str) -> bytes:
    """The enrolment key an API token gives: whoever holds the token (the coordinator's
    operator) can start workers the coordinator accepts."""
    return hmac.new(token.encode(), b"islandgp worker enrolment v1", hashlib.sha256).digest()


def enrolment_proof(key: bytes, worker: str, public_key: bytes) -> bytes:
    """Proof that the holder of the enrolment key vouches for this worker id and key."""
    return hmac.new(key, b"enrol\0" + worker.encode() + b"\0" + public_key, hashlib.sha256).digest()


def enrolled(key: bytes, worker: str, public_key: bytes, proof: bytes) -> bool:
    return hmac.compare_digest(proof, enrolment_proof(key, worker, public_key))


def enrol_key_from_env(environ: dict[str, str]) -> bytes | None:
    """The enrolment key in ISLANDGP_ENROL_KEY (hex), or None; TrustError when malformed."""
    text = environ.get(ENROL_ENV)
    if not text:
        return None
    try:
        key = bytes.fromhex(text.strip())
    except ValueError:
        raise TrustError("enrolment", f"{ENROL_ENV} must be hex") from None
    if len(key) < 16:
        raise TrustError("enrolment", f"{ENROL_ENV} must be at least 16 bytes (32 hex digits)")
    return key


class Credentials:
    """What an island signs with: its assignment's id and secret, and the job key."""

    def __init__(self, assignment: str, secret: bytes, job_key: bytes):
        self.assignment = assignment
        self.secret = secret
        self.job_key = job_key

    @classmethod
    def fresh(cls, job_key: bytes | None = None) -> Credentials:
        return cls(new_id(), new_secret(), job_key or new_secret())

    def to_text(self) -> str:
        """`assignment:secret:jobkey` in hex, for ISLANDGP_CREDENTIALS (a local island's
        environment, private to its user)."""
        return f"{self.assignment}:{self.secret.hex()}:{self.job_key.hex()}"

    @classmethod
    def from_text(cls, text: str) -> Credentials:
        try:
            aid, secret, job_key = text.strip().split(":")
            return cls(aid, bytes.fromhex(secret), bytes.fromhex(job_key))
        except ValueError:
            raise TrustError("credentials", "expected ASSIGNMENT:SECRET:JOBKEY in hex") from None

    def sign(self, body: bytes) -> bytes:
        return seal_hmac(self.secret, self.assignment, body)

    def sign_migrants(self, body: bytes) -> bytes:
        return seal_hmac(self.job_key, JOB_SIGNER, body)

    def open_control(self, blob: bytes) -> bytes:
        return open_hmac(blob, {self.assignment: self.secret}).body

    def open_migrants(self, blob: bytes, max_bytes: int | None = None) -> bytes:
        return open_hmac(blob, {JOB_SIGNER: self.job_key}, max_bytes).body
