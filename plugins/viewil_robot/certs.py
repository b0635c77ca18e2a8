"""Test credentials for a robot host and its clients: ``python -m viewil_robot.certs OUT_DIR``.

Writes, with the ``cryptography`` package (``pip install 'viewil[host]'``):

- ``ca.pem`` / ``ca-key.pem``: a certificate authority (the ``root_ca_certificate`` of both sides);
- ``host.pem`` / ``host-key.pem``: the host's certificate (common name ``robot-host``, valid for ``localhost``,
  127.0.0.1 and ::1 plus any ``--host-name``), signed by the CA;
- ``operator.pem`` / ``operator-key.pem`` and ``observer.pem`` / ``observer-key.pem``: two client certificates whose
  common names are the identities the host's access control knows (``operator``, ``observer``);
- ``credentials.txt``: the host's user/password dictionary (``user:password`` lines) for the same two users, and
  ``operator.password`` / ``observer.password``, each client's password alone (a fresh random one per run).

Private keys and passwords are written owner-readable only (0600). These are for testing and for a first set-up; a
site with its own PKI issues its own certificates with the same common names.
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import os
import secrets
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["IDENTITIES", "HOST_COMMON_NAME", "write_credentials", "main"]

#: the client identities written: certificate common names and user names alike
IDENTITIES = ("operator", "observer")
HOST_COMMON_NAME = "robot-host"


def _crypto():  # type: ignore[no-untyped-def]
    try:
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise SystemExit(
            "the cryptography package is needed to write certificates: pip install 'viewil[host]'"
        ) from exc
    return x509, hashes, serialization, ec, ExtendedKeyUsageOID, NameOID


def _write(path: Path, data: bytes, *, private: bool) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.chmod(path, 0o600 if private else 0o644)


def write_credentials(
    out_dir: str | Path, *, host_names: Sequence[str] = (), valid_days: int = 365, ca_name: str = "viewil test CA"
) -> dict[str, Path]:
    """Write the files of the module docstring into ``out_dir`` (created); returns name -> path."""
    x509, hashes, serialization, ec, eku, name_oid = _crypto()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)
    until = now + dt.timedelta(days=valid_days)
    written: dict[str, Path] = {}

    def pem_key(key) -> bytes:  # type: ignore[no-untyped-def]
        return key.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )

    def save(name: str, data: bytes, *, private: bool) -> None:
        path = out / name
        _write(path, data, private=private)
        written[name] = path

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_subject = x509.Name([x509.NameAttribute(name_oid.COMMON_NAME, ca_name)])
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_subject)
        .issuer_name(ca_subject)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now)
        .not_valid_after(until)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    save("ca.pem", ca.public_bytes(serialization.Encoding.PEM), private=False)
    save("ca-key.pem", pem_key(ca_key), private=True)

    def leaf(common_name: str, *, server: bool, names: Sequence[str]) -> None:
        key = ec.generate_private_key(ec.SECP256R1())
        builder = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(name_oid.COMMON_NAME, common_name)]))
            .issuer_name(ca_subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now)
            .not_valid_after(until)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.ExtendedKeyUsage([eku.SERVER_AUTH, eku.CLIENT_AUTH] if server else [eku.CLIENT_AUTH]),
                critical=False,
            )
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        )
        alt: list[Any] = []
        for n in names:
            try:
                alt.append(x509.IPAddress(ipaddress.ip_address(n)))
            except ValueError:
                alt.append(x509.DNSName(n))
        builder = builder.add_extension(x509.SubjectAlternativeName(alt or [x509.DNSName(common_name)]), critical=False)
        cert = builder.sign(ca_key, hashes.SHA256())
        stem = "host" if server else common_name
        save(f"{stem}.pem", cert.public_bytes(serialization.Encoding.PEM), private=False)
        save(f"{stem}-key.pem", pem_key(key), private=True)

    leaf(HOST_COMMON_NAME, server=True, names=("localhost", "127.0.0.1", "::1", *host_names))
    lines = []
    for who in IDENTITIES:
        leaf(who, server=False, names=(who,))
        password = secrets.token_urlsafe(24)
        save(f"{who}.password", (password + "\n").encode(), private=True)
        lines.append(f"{who}:{password}")
    save("credentials.txt", ("\n".join(lines) + "\n").encode(), private=True)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m viewil_robot.certs",
        description="write a test CA, a robot host's and two clients' (operator, observer) certificates and passwords",
    )
    parser.add_argument("out_dir", help="folder to write into (created)")
    parser.add_argument(
        "--host-name",
        action="append",
        default=[],
        metavar="NAME",
        help="another DNS name or IP address the host's certificate is valid for (repeatable)",
    )
    parser.add_argument("--days", type=int, default=365, help="validity in days (default 365)")
    parser.add_argument("--ca-name", default="viewil test CA", help="the CA's common name")
    args = parser.parse_args(argv)
    if args.days < 1:
        parser.error("--days must be at least 1")
    written = write_credentials(args.out_dir, host_names=args.host_name, valid_days=args.days, ca_name=args.ca_name)
    sys.stdout.write(f"wrote {', '.join(sorted(written))} to {Path(args.out_dir)}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
