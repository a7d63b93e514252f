"""`fascdf rig-emulator --make-certs DIR`: a self-signed server and client certificate pair.

For tests and labs: the emulator (server) and the rig interface (client) each get an RSA
2048 key and a self-signed X.509 v3 certificate as OPC UA wants it (OPC 10000-6 6.2.2):
the application URI in subjectAltName (with localhost, this host's name and 127.0.0.1),
key usages for signing and encryption, serverAuth or clientAuth. Both sides trust by
pinning: the emulator trusts DIR/client_cert.pem (and every certificate in DIR/trusted/),
the rig interface trusts DIR/server_cert.pem. Keys are written unencrypted, mode 0600.
"""
from __future__ import annotations

import datetime
import ipaddress
import socket
from pathlib import Path

from fascdf.errors import UserError
from fascdf.files import atomic_write

SERVER_URI = "urn:fascdf:rig:emulator"
CLIENT_URI = "urn:fascdf:rig:interface"
#: The file names in a certificates folder (rig_fmu/README.md, "Certificates").
SERVER_CERT, SERVER_KEY = "server_cert.pem", "server_key.pem"
CLIENT_CERT, CLIENT_KEY = "client_cert.pem", "client_key.pem"
TRUSTED_FOLDER = "trusted"
VALID_DAYS = 365 * 5


def _certificate(common_name: str, uri: str, server: bool, days: int) -> tuple[bytes, bytes]:
    """(certificate PEM, private key PEM) of a self-signed OPC UA application certificate."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import rsa
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name),
                      x509.NameAttribute(NameOID.ORGANIZATION_NAME, "fascdf")])
    hosts = sorted({"localhost", socket.gethostname()})
    alt_names = [x509.UniformResourceIdentifier(uri), *(x509.DNSName(h) for h in hosts),
                 x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
    now = datetime.datetime.now(datetime.UTC)
    public_key = key.public_key()
    certificate = (
        x509.CertificateBuilder()
        .subject_name(name).issuer_name(name).public_key(public_key)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(days=1))
        .not_valid_after(now + datetime.timedelta(days=days))
        .add_extension(x509.SubjectAlternativeName(alt_names), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=True, key_encipherment=True,
                                     data_encipherment=True, key_agreement=False, key_cert_sign=True,
                                     crl_sign=False, encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH if server
                                              else ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public_key), critical=False)
        .sign(key, hashes.SHA256())
    )
    key_pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                serialization.NoEncryption())
    return certificate.public_bytes(serialization.Encoding.PEM), key_pem


def make_certificates(folder: Path, days: int = VALID_DAYS) -> list[Path]:
    """Write the server and client certificates and keys into folder; the paths written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UserError("rig-emulator", "--make-certs", f"cannot create {folder} ({error.strerror})",
                        "give a folder you can write") from None
    existing = [folder / n for n in (SERVER_CERT, SERVER_KEY, CLIENT_CERT, CLIENT_KEY) if (folder / n).exists()]
    if existing:
        raise UserError("rig-emulator", "--make-certs", f"{existing[0]} exists already",
                        "give an empty folder (certificates are never overwritten)")
    written = []
    for common_name, uri, server, cert_name, key_name in (
            ("fascdf rig emulator", SERVER_URI, True, SERVER_CERT, SERVER_KEY),
            ("fascdf rig interface", CLIENT_URI, False, CLIENT_CERT, CLIENT_KEY)):
        cert_pem, key_pem = _certificate(common_name, uri, server, days)
        atomic_write(folder / key_name, key_pem, private=True)
        atomic_write(folder / cert_name, cert_pem)
        written += [folder / cert_name, folder / key_name]
    return written


def trusted_client_certificates(folder: Path) -> list[Path]:
    """The client certificates the emulator trusts: client_cert.pem and trusted/*.pem|der."""
    paths = [folder / CLIENT_CERT] if (folder / CLIENT_CERT).is_file() else []
    trusted = folder / TRUSTED_FOLDER
    if trusted.is_dir():
        paths += sorted(p for p in trusted.iterdir() if p.suffix.lower() in (".pem", ".der", ".crt"))
    return paths


def certificate_der(path: Path) -> bytes:
    """A certificate file (PEM or DER) as DER bytes, for comparing with what a peer sends."""
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    data = path.read_bytes()
    load = x509.load_pem_x509_certificate if b"-----BEGIN" in data else x509.load_der_x509_certificate
    return load(data).public_bytes(serialization.Encoding.DER)
