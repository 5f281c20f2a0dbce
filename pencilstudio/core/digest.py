"""blake2b, the hash of the caches' keys, without importing hashlib.

hashlib loads OpenSSL's libcrypto for its other hashes as it is imported: 5 ms
of a render's start, which needs none of them. Its blake2b is the ``_blake2``
module's, the same digests.
"""

try:
    from _blake2 import blake2b
except ImportError:  # (a Python built without it)
    from hashlib import blake2b

__all__ = ["blake2b"]
