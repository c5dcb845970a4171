"""The DDS Security keystore of a scenario (`ncs keys`), after SROS2's: an identity CA and a
permissions CA, one identity per process of the run (role and loop in its subject), signed
governance documents (one per protection level) and, per identity, a signed permissions document
granting exactly the topics its role publishes and subscribes (from ncs-check, defined once in
common/dds_security.cpp). Everything through the openssl command line. docs/SECURITY.md.

  keystore/public/{identity_ca,permissions_ca}.cert.pem
  keystore/private/{identity_ca,permissions_ca}.key.pem           (0600)
  keystore/governance/governance_{encrypt,sign,none}.{xml,p7s}
  keystore/enclaves/<identity>/{key.pem (0600), cert.pem, permissions.xml, permissions.p7s}

Re-running is idempotent (what exists and matches is kept; identities the scenario adds are
created); --force renews everything. check_keystore() verifies the files a run needs and names
the first bad one (missing, expired, signed by another CA, tampered, stale for the scenario).
"""
import datetime
import os
import subprocess
import tempfile

from .paths import log

DAYS = 3650
DOMAINS = (0, 232)
PROTECTIONS = {
    # level: (discovery/liveliness protection, metadata protection, data protection)
    "encrypt": ("SIGN", "SIGN", "ENCRYPT"),
    "sign": ("SIGN", "SIGN", "SIGN"),
    "none": ("SIGN", "NONE", "NONE"),
}
ORG = "ncs"


class KeystoreError(Exception):
    pass


def openssl(*args, input=None):
    p = subprocess.run(["openssl"] + list(args), input=input, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    if p.returncode != 0:
        raise KeystoreError(f"openssl {' '.join(args[:2])}: {p.stderr.decode(errors='replace').strip()}")
    return p.stdout.decode(errors="replace")


def _paths(ks):
    return {
        "identity_ca_cert": os.path.join(ks, "public", "identity_ca.cert.pem"),
        "identity_ca_key": os.path.join(ks, "private", "identity_ca.key.pem"),
        "permissions_ca_cert": os.path.join(ks, "public", "permissions_ca.cert.pem"),
        "permissions_ca_key": os.path.join(ks, "private", "permissions_ca.key.pem"),
    }


def governance_file(ks, level, ext="p7s"):
    return os.path.join(ks, "governance", f"governance_{level}.{ext}")


def enclave(ks, name):
    return os.path.join(ks, "enclaves", name)


def _new_key(path):
    old = os.umask(0o077)
    try:
        openssl("ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", path)
    finally:
        os.umask(old)
    os.chmod(path, 0o600)


def _new_ca(cert, key, cn):
    _new_key(key)
    openssl("req", "-new", "-x509", "-sha256", "-key", key, "-out", cert, "-days", str(DAYS),
            "-subj", f"/O={ORG}/CN={cn}", "-addext", "basicConstraints=critical,CA:TRUE",
            "-addext", "keyUsage=critical,keyCertSign,cRLSign,digitalSignature")


def subject_of(name):
    """The subject of an identity: its role and loop in the CN ("sensor.loop0"), the organisation."""
    return f"/O={ORG}/CN={name}"


def subject_rfc2253(cert):
    return openssl("x509", "-in", cert, "-noout", "-subject", "-nameopt", "RFC2253").strip().split("=", 1)[1].strip()


def not_after(cert):
    text = openssl("x509", "-in", cert, "-noout", "-enddate").strip().split("=", 1)[1]
    return datetime.datetime.strptime(text.replace(" GMT", ""), "%b %d %H:%M:%S %Y")


def _new_identity(d, name, p):
    key, cert = os.path.join(d, "key.pem"), os.path.join(d, "cert.pem")
    _new_key(key)
    csr = openssl("req", "-new", "-sha256", "-key", key, "-subj", subject_of(name))
    with tempfile.NamedTemporaryFile("w", suffix=".csr") as f:
        f.write(csr)
        f.flush()
        serial = "0x" + os.urandom(8).hex()
        openssl("x509", "-req", "-sha256", "-in", f.name, "-CA", p["identity_ca_cert"], "-CAkey", p["identity_ca_key"],
                "-set_serial", serial, "-days", str(DAYS), "-out", cert)


XSI = "http://www.w3.org/2001/XMLSchema-instance"
OMG_SCHEMAS = "http://www.omg.org/spec/DDS-SECURITY/20170901"


def governance_xml(level):
    disc, meta, data = PROTECTIONS[level]
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- ncs governance ({level}): written by `tools/ncs keys`, signed by the permissions CA. -->
<dds xmlns:xsi="{XSI}" xsi:noNamespaceSchemaLocation="{OMG_SCHEMAS}/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>{DOMAINS[0]}</min><max>{DOMAINS[1]}</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>{disc}</discovery_protection_kind>
      <liveliness_protection_kind>{disc}</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>{meta}</metadata_protection_kind>
          <data_protection_kind>{data}</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"""


def _topics(kind, topics):
    if not topics:
        return ""
    inner = "".join(f"\n            <topic>{t}</topic>" for t in topics)
    return f"\n        <{kind}>\n          <topics>{inner}\n          </topics>\n        </{kind}>"


def permissions_xml(ident, subject, valid_from, valid_to):
    """Exactly the topics of the identity's role (and loops); everything else denied."""
    # Always a rule for the domains (joining them needs one), its topics only if the role has any.
    domains = f"<domains><id_range><min>{DOMAINS[0]}</min><max>{DOMAINS[1]}</max></id_range></domains>"
    topics = _topics("publish", ident["publish"]) + _topics("subscribe", ident["subscribe"])
    allow = f"""
      <allow_rule>
        {domains}{topics}
      </allow_rule>"""
    name, role, loops = ident["name"], ident["role"], ", ".join(ident["loops"]) or "-"
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- ncs permissions of {name} (role {role}, loops {loops}): written by `tools/ncs keys`. -->
<dds xmlns:xsi="{XSI}" xsi:noNamespaceSchemaLocation="{OMG_SCHEMAS}/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{ident["name"]}">
      <subject_name>{subject}</subject_name>
      <validity>
        <not_before>{valid_from}</not_before>
        <not_after>{valid_to}</not_after>
      </validity>{allow}
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"""


def _sign(xml_path, p7s_path, p):
    openssl("smime", "-sign", "-text", "-in", xml_path, "-out", p7s_path, "-signer", p["permissions_ca_cert"],
            "-inkey", p["permissions_ca_key"])


def _write_signed(xml_path, text, p, renew):
    """Writes and signs a document unless the same text is already there, signed."""
    p7s = os.path.splitext(xml_path)[0] + ".p7s"
    if not renew and os.path.exists(xml_path) and os.path.exists(p7s):
        with open(xml_path) as f:
            if f.read() == text:
                return False
    with open(xml_path, "w") as f:
        f.write(text)
    _sign(xml_path, p7s, p)
    return True


def _validity_strings(cert, end=None):
    end = end or not_after(cert)
    return "2000-01-01T00:00:00", end.strftime("%Y-%m-%dT%H:%M:%S")


def create_keystore(ks, identities, force=False):
    """Creates or extends the keystore for these identities; returns what it made."""
    for sub in ("public", "private", "governance", "enclaves"):
        os.makedirs(os.path.join(ks, sub), exist_ok=True)
    os.chmod(os.path.join(ks, "private"), 0o700)
    p = _paths(ks)
    made = []
    renew_all = force
    for ca in ("identity_ca", "permissions_ca"):
        if force or not (os.path.exists(p[ca + "_cert"]) and os.path.exists(p[ca + "_key"])):
            _new_ca(p[ca + "_cert"], p[ca + "_key"], f"ncs {ca.replace('_ca', '')} CA")
            made.append(p[ca + "_cert"])
            renew_all = True  # a new CA invalidates what it signed
    for level in PROTECTIONS:
        if _write_signed(governance_file(ks, level, "xml"), governance_xml(level), p, renew_all):
            made.append(governance_file(ks, level))
    for ident in identities:
        d = enclave(ks, ident["name"])
        os.makedirs(d, exist_ok=True)
        cert = os.path.join(d, "cert.pem")
        if renew_all or not (os.path.exists(cert) and os.path.exists(os.path.join(d, "key.pem"))):
            _new_identity(d, ident["name"], p)
            made.append(cert)
        vf, vt = _validity_strings(cert)
        if _write_signed(os.path.join(d, "permissions.xml"), permissions_xml(ident, subject_rfc2253(cert), vf, vt), p,
                         renew_all or cert in made):
            made.append(os.path.join(d, "permissions.p7s"))
    return made


def _verify_smime(doc, ca):
    """The signed text of `doc`, verified against the permissions CA; KeystoreError if not."""
    try:
        return openssl("smime", "-verify", "-in", doc, "-CAfile", ca, "-text").replace("\r\n", "\n")
    except KeystoreError as e:
        raise KeystoreError(f"{doc}: signature does not verify against {ca} (tampered, or signed by another CA): "
                            f"{str(e).splitlines()[-1] if str(e) else e}")


def _cert_info(cert):
    """(RFC 2253 subject, notAfter, public key PEM) of a certificate, in one openssl call."""
    out = openssl("x509", "-in", cert, "-noout", "-subject", "-nameopt", "RFC2253", "-enddate", "-pubkey")
    subject = end = None
    for line in out.splitlines():
        if line.startswith("subject="):
            subject = line.split("=", 1)[1].strip()
        elif line.startswith("notAfter="):
            end = datetime.datetime.strptime(line.split("=", 1)[1].replace(" GMT", "").strip(), "%b %d %H:%M:%S %Y")
    return subject, end, out[out.index("-----BEGIN PUBLIC KEY-----"):]


def check_identity(ks, ident, protection):
    """Raises KeystoreError naming the first file of `ident` that a run would refuse."""
    p = _paths(ks)
    d = enclave(ks, ident["name"])
    cert, key, perms = (os.path.join(d, f) for f in ("cert.pem", "key.pem", "permissions.p7s"))
    for f in (cert, key, perms):
        if not os.path.isfile(f):
            raise KeystoreError(f"{f}: missing (identity '{ident['name']}': run `tools/ncs keys SCENARIO`)")
        if not os.access(f, os.R_OK):
            raise KeystoreError(f"{f}: not readable")
    v = subprocess.run(["openssl", "verify", "-CAfile", p["identity_ca_cert"], cert], stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True)
    if v.returncode != 0:
        why = "has expired" if "expired" in v.stdout else ("is not yet valid" if "not yet valid" in v.stdout else
                                                           "is not signed by the identity CA " + p["identity_ca_cert"])
        raise KeystoreError(f"{cert}: the certificate {why} ({v.stdout.strip().splitlines()[-1]})")
    try:
        subject, end, pub_cert = _cert_info(cert)
    except (KeystoreError, ValueError) as e:
        raise KeystoreError(f"{cert}: not a certificate: {e}")
    try:
        pub_key = openssl("pkey", "-in", key, "-pubout")
    except KeystoreError as e:
        raise KeystoreError(f"{key}: not a private key: {e}")
    if pub_cert.strip() != pub_key.strip():
        raise KeystoreError(f"{key}: does not belong to {cert}")
    if os.stat(key).st_mode & 0o077:
        raise KeystoreError(f"{key}: readable by others (mode {oct(os.stat(key).st_mode & 0o777)}): expected 0600")
    text = _verify_smime(perms, p["permissions_ca_cert"])
    if f"<subject_name>{subject}</subject_name>" not in text:
        raise KeystoreError(f"{perms}: grants another subject than {cert} ({subject})")
    vf, vt = _validity_strings(cert, end)
    if text.strip() != permissions_xml(ident, subject, vf, vt).strip():
        raise KeystoreError(f"{perms}: does not grant what the scenario needs of '{ident['name']}' "
                            f"(the scenario changed?): run `tools/ncs keys SCENARIO` again")


def check_keystore(ks, identities, protection):
    """Every file a run of these identities loads; raises KeystoreError naming the first bad one."""
    from concurrent.futures import ThreadPoolExecutor
    if not os.path.isdir(ks):
        raise KeystoreError(f"{ks}: no keystore (create it with `tools/ncs keys SCENARIO --keystore {ks}`)")
    p = _paths(ks)
    for f in (p["identity_ca_cert"], p["permissions_ca_cert"], governance_file(ks, protection)):
        if not os.path.isfile(f):
            raise KeystoreError(f"{f}: missing (run `tools/ncs keys SCENARIO`)")
    for ca in (p["identity_ca_cert"], p["permissions_ca_cert"]):
        if subprocess.run(["openssl", "x509", "-in", ca, "-noout", "-checkend", "0"], stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL).returncode != 0:
            raise KeystoreError(f"{ca}: the CA certificate has expired or is not a certificate")
    _verify_smime(governance_file(ks, protection), p["permissions_ca_cert"])
    # openssl is slow to start on a loaded host: the identities in parallel, the first error in order.
    with ThreadPoolExecutor(max_workers=8) as pool:
        futures = [pool.submit(check_identity, ks, ident, protection) for ident in identities]
    for f in futures:
        f.result()


def require_keystore(info):
    """Before anything of a secured run starts: every identity of the plan must load."""
    sec = info.get("security") or {}
    if not sec.get("enabled"):
        return
    try:
        check_keystore(sec["keystore"], info["identities"], sec["protection"])
    except KeystoreError as e:
        hint = ""
        if sec.get("by_default"):
            hint = (f"\n  this run is reachable from the network ({sec['by_default']}), so dds.security.enabled "
                    f"defaults to true; create the keys with `tools/ncs keys SCENARIO`, or write "
                    f"dds.security.enabled: false explicitly to run it unprotected")
        log(f"DDS Security: {e}{hint}")
        raise SystemExit(2)

