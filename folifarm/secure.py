"""A secure farm set-up in one directory: TLS certificates, passwords, Zenoh configs with an
access-control list per role (``folifarm up --secure DIR`` makes it when ``DIR`` is empty;
``deploy/README.md`` walks through it).

:func:`make_secure_dir` writes, into ``DIR``:

* ``ca.pem`` / ``ca.key`` — a local certificate authority (``cryptography``; ECDSA P-256),
  and ``router.pem`` / ``router.key`` — the coordinator's TLS certificate for ``hosts``
  (DNS names or IP addresses; ``localhost`` and ``127.0.0.1`` always). Keys are 0600.
* ``users.txt`` — the router's user/password dictionary (``worker:…``, ``client:…``,
  random passwords).
* ``router.json5`` — the coordinator: router mode, listening on ``tls/<host>:<port>`` only
  (``transport/link/protocols = ["tls"]``), user/password authentication required, and the
  access-control list (``default_permission: deny``):

  ======== ================================================================================
  role     allowed (ingress from the session unless said otherwise)
  ======== ================================================================================
  client   query ``<p>/plan``, ``<p>/status``, ``<p>/validate/*``; replies to it on those
           keys (egress)
  worker   query ``<p>/jobs/next``, ``<p>/jobs/result``, ``<p>/problem/*`` (+ replies);
  NAME     put ``<p>/jobs/feedback``; learn of the coordinator's subscribers to feedback
           and heartbeats (``declare_subscriber``, egress: a declared publisher drops puts
           no known subscriber matches); subscribe to ``<p>/jobs/cancel`` (+ its puts,
           egress); and, for its own worker ids ``NAME-…`` only: put
           ``<p>/workers/heartbeat/NAME-…``, the liveliness token
           ``<p>/alive/worker/NAME-…``, declare the queryable ``<p>/validate/NAME-…`` and
           reply on it (+ its queries, egress)
  ======== ================================================================================

  ``worker`` is the shared identity of ``worker.json5`` (ids ``worker-…``); ``folifarm
  secure add-worker DIR NAME`` (:func:`add_worker`) adds identity ``NAME`` with a password
  of its own, so one machine's credential cannot heartbeat, hold a token or serve
  execution checks for another's ids. Nothing else: no session may declare a queryable but
  a worker's execution checks (``<p>/plan`` and the rest are the coordinator's, in the
  router process), publish a cancel, or query as another role.
* ``worker.json5`` / ``client.json5`` — client-mode configs connecting over TLS (the CA
  verifies the router's certificate) with their role's user and password.

Anyone holding ``worker.json5`` acts as a worker (its results are still verified by the
coordinator); keep it and ``client.json5`` private (0600).
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import secrets
from pathlib import Path

from folifarm.shared.errors import FolifarmError
from folifarm.shared.keys import Keys

ROLES = ("worker", "client")


def _write(path: Path, data: bytes | str, private: bool = False) -> None:
    raw = data.encode() if isinstance(data, str) else data
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(raw)


def make_certificates(directory: Path, hosts: tuple[str, ...]) -> None:
    """A CA and the router's certificate (see the module docstring)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.UTC)
    later = now + datetime.timedelta(days=825)

    def pem_key(k) -> bytes:
        return k.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                               serialization.NoEncryption())

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "folifarm local CA")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name)
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now).not_valid_after(later)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(False, False, False, False, False, True, True, False,
                                       False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    names: list[x509.GeneralName] = []
    for h in dict.fromkeys(("localhost", "127.0.0.1", *hosts)):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME,
                                                        "folifarm-coordinator")]))
            .issuer_name(ca_name).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now).not_valid_after(later)
            .add_extension(x509.SubjectAlternativeName(names), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.SERVER_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    _write(directory / "ca.key", pem_key(ca_key), private=True)
    _write(directory / "ca.pem", ca.public_bytes(serialization.Encoding.PEM))
    _write(directory / "router.key", pem_key(key), private=True)
    _write(directory / "router.pem", cert.public_bytes(serialization.Encoding.PEM))


def access_control(keys: Keys) -> dict:
    """The router's ``access_control`` section (see the module docstring)."""
    p = keys.prefix
    rules = [
        {"id": "client-queries", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": [keys.plan, keys.status]},
        {"id": "client-replies", "permission": "allow", "flows": ["egress"],
         "messages": ["reply"], "key_exprs": [keys.plan, keys.status]},
        {"id": "worker-queries", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": [keys.job_next, keys.job_result, f"{p}/problem/*"]},
        {"id": "worker-replies", "permission": "allow", "flows": ["egress"],
         "messages": ["reply"], "key_exprs": [keys.job_next, keys.job_result, f"{p}/problem/*"]},
        # the coordinator's subscriptions to what workers put: a worker's declared
        # publishers drop the puts no subscriber it knows of matches (without this rule
        # heartbeats and feedback stopped seconds after start, issue 26)
        {"id": "worker-put-subscribers", "permission": "allow", "flows": ["egress"],
         "messages": ["declare_subscriber"], "key_exprs": [keys.feedback, keys.heartbeat_any]},
        {"id": "worker-cancel-subscription", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber"], "key_exprs": [keys.cancel]},
        {"id": "worker-cancels", "permission": "allow", "flows": ["egress"],
         "messages": ["put"], "key_exprs": [keys.cancel]},
        # execution checks: each worker serves <p>/validate/<id>, clients query it
        {"id": "client-validate", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": [keys.validate_any]},
        {"id": "client-validate-replies", "permission": "allow", "flows": ["egress"],
         "messages": ["reply"], "key_exprs": [keys.validate_any]},
    ]
    acl = {
        "enabled": True, "default_permission": "deny", "rules": rules,
        "subjects": [{"id": "clients", "usernames": ["client"]}],
        "policies": [
            {"id": "client-policy", "subjects": ["clients"],
             "rules": ["client-queries", "client-replies", "client-validate",
                       "client-validate-replies"]},
        ],
    }
    # the shared worker credential is an identity too: it speaks for ids worker-… only
    return add_worker_identity(acl, keys, "worker")


def worker_identity_rules(keys: Keys, name: str) -> list[dict]:
    """The rules of worker identity ``name`` alone: its processes' ids are ``name-…``
    (:func:`folifarm.shared.zenoh_config.worker_id_prefix`), and only they may heartbeat,
    hold a liveliness token or serve execution checks under those ids."""
    own = f"{name}-$*"

    def under(any_key: str) -> str:  # "<…>/*" -> "<…>/NAME-$*"
        return any_key[:-1] + own

    return [
        {"id": f"w-{name}-puts", "permission": "allow", "flows": ["ingress"],
         "messages": ["put"], "key_exprs": [keys.feedback, under(keys.heartbeat_any)]},
        {"id": f"w-{name}-token", "permission": "allow", "flows": ["ingress"],
         "messages": ["liveliness_token"], "key_exprs": [under(keys.worker_alive_any)]},
        {"id": f"w-{name}-validate-queryable", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_queryable", "reply"], "key_exprs": [under(keys.validate_any)]},
        {"id": f"w-{name}-validate-queries", "permission": "allow", "flows": ["egress"],
         "messages": ["query"], "key_exprs": [under(keys.validate_any)]},
    ]


#: the worker rules every identity shares (jobs, problems, cancels): they name no worker id
SHARED_WORKER_RULES = ("worker-queries", "worker-replies", "worker-put-subscribers",
                       "worker-cancel-subscription", "worker-cancels")


def add_worker_identity(acl: dict, keys: Keys, name: str) -> dict:
    """``acl`` (an ``access_control`` section) with identity ``name`` added: a subject of
    its own user name and a policy of :func:`worker_identity_rules` plus the shared ones."""
    rules = [r for r in acl["rules"] if not r["id"].startswith(f"w-{name}-")]
    mine = worker_identity_rules(keys, name)
    return {**acl, "rules": rules + mine,
            "subjects": [x for x in acl["subjects"] if x["id"] != f"worker-{name}"]
            + [{"id": f"worker-{name}", "usernames": [name]}],
            "policies": [x for x in acl["policies"] if x["id"] != f"worker-{name}-policy"]
            + [{"id": f"worker-{name}-policy", "subjects": [f"worker-{name}"],
                "rules": [*SHARED_WORKER_RULES, *(r["id"] for r in mine)]}]}


def add_worker(directory: str | os.PathLike[str], name: str) -> Path:
    """Credentials for one worker (machine) ``name`` in the secure set-up ``DIR``: a user
    and password of its own in ``users.txt``, its rules in ``router.json5`` (restart the
    coordinator to load them), and ``worker-NAME.json5`` (0600) for ``folifarm worker
    --config``. A worker with it can speak only for the ids ``NAME-…`` (issue 26: with the
    shared ``worker`` credential anyone holding it could heartbeat, hold tokens and serve
    execution checks for any worker id). Returns the new config's path."""
    d = Path(directory)
    if not is_secure_dir(d):
        raise FolifarmError(f"{d} holds no secure set-up (make one with folifarm up --secure "
                            "DIR or python -m folifarm.secure DIR)")
    if not valid_identity(name):
        raise FolifarmError(f"worker name {name!r}: use letters, digits and _ (not "
                            f"{' or '.join(ROLES)})")
    users = dict(line.split(":", 1) for line in (d / "users.txt").read_text().splitlines()
                 if ":" in line)
    if name in users:
        raise FolifarmError(f"worker {name!r} already has credentials in {d}/users.txt")
    router = json.loads((d / "router.json5").read_text())
    plan_key = next(r["key_exprs"][0] for r in router["access_control"]["rules"]
                    if r["id"] == "client-queries")
    keys = Keys(plan_key.rsplit("/", 1)[0])  # the farm's prefix: "<p>/plan"
    router["access_control"] = add_worker_identity(router["access_control"], keys, name)
    password = secrets.token_urlsafe(18)
    worker = json.loads((d / "worker.json5").read_text())
    worker["transport"]["auth"]["usrpwd"] = {"user": name, "password": password}
    _write(d / "users.txt", "".join(f"{u}:{p}\n" for u, p in {**users, name: password}.items()),
           private=True)
    _write(d / "router.json5", json.dumps(router, indent=2), private=True)
    out = d / f"worker-{name}.json5"
    _write(out, json.dumps(worker, indent=2), private=True)
    return out


def valid_identity(name: str) -> bool:
    """A worker identity name: letters, digits and ``_`` (no ``-``: it ends the name in
    the worker ids ``NAME-…``), not a role's name."""
    return (0 < len(name) <= 32 and all(c.isalnum() or c == "_" for c in name)
            and name.isascii() and name not in ROLES)


def router_config(directory: Path, listen: str, keys: Keys) -> dict:
    d = directory.resolve()
    return {
        "mode": "router",
        "listen": {"endpoints": [listen]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "link": {"protocols": ["tls"],
                     "tls": {"listen_private_key": str(d / "router.key"),
                             "listen_certificate": str(d / "router.pem"),
                             "root_ca_certificate": str(d / "ca.pem")},
                     "tx": {"lease": 2000, "keep_alive": 4}},
            "auth": {"usrpwd": {"dictionary_file": str(d / "users.txt")}},
        },
        "access_control": access_control(keys),
    }


def session_config(directory: Path, connect: str, role: str, password: str) -> dict:
    d = directory.resolve()
    return {
        "mode": "client",
        "connect": {"endpoints": [connect], **({"timeout_ms": -1} if role == "worker" else {})},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {"protocols": ["tls"],
                     "tls": {"root_ca_certificate": str(d / "ca.pem")},
                     "tx": {"lease": 2000, "keep_alive": 4}},
            "auth": {"usrpwd": {"user": role, "password": password}},
        },
    }


def make_secure_dir(directory: str | os.PathLike[str], listen: str, *,
                    prefix: str = "folifarm", hosts: tuple[str, ...] = ()) -> Path:
    """Write the whole set-up for a router listening on ``listen`` (``tls/HOST:PORT``)."""
    d = Path(directory)
    if not listen.startswith("tls/"):
        raise FolifarmError(f"a secure farm listens on a tls/ endpoint, not {listen!r}")
    d.mkdir(parents=True, exist_ok=True)
    host = listen[4:].rsplit(":", 1)[0].strip("[]")
    connect_host = {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host)
    port = listen.rsplit(":", 1)[1]
    keys = Keys(prefix)
    make_certificates(d, (*hosts, host, connect_host))
    passwords = {r: secrets.token_urlsafe(18) for r in ROLES}
    _write(d / "users.txt", "".join(f"{r}:{passwords[r]}\n" for r in ROLES), private=True)
    _write(d / "router.json5", json.dumps(router_config(d, listen, keys), indent=2),
           private=True)
    connect = f"tls/{connect_host if ':' not in connect_host else f'[{connect_host}]'}:{port}"
    for r in ROLES:
        _write(d / f"{r}.json5", json.dumps(session_config(d, connect, r, passwords[r]),
                                            indent=2), private=True)
    return d


def listen_endpoint(directory: str | os.PathLike[str]) -> str:
    """The endpoint ``DIR/router.json5`` listens on."""
    try:
        return json.loads((Path(directory) / "router.json5").read_text())["listen"][
            "endpoints"][0]
    except (OSError, ValueError, KeyError, IndexError) as exc:
        raise FolifarmError(f"{directory}/router.json5: no listen endpoint ({exc})") from exc


def is_secure_dir(directory: str | os.PathLike[str]) -> bool:
    d = Path(directory)
    return all((d / f).is_file() for f in ("router.json5", "worker.json5", "client.json5",
                                           "ca.pem", "router.pem", "router.key", "users.txt"))


def main(argv: list[str] | None = None) -> int:
    """``python -m folifarm.secure DIR --listen tls/0.0.0.0:7447 --host coord.example``."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m folifarm.secure",
                                description="Make a secure farm set-up in DIR: local CA, the "
                                "coordinator's TLS certificate, passwords, and router/worker/"
                                "client Zenoh configs with access control (deploy/README.md).")
    p.add_argument("directory", metavar="DIR")
    p.add_argument("--listen", default="tls/127.0.0.1:7447",
                   help="the coordinator's endpoint (tls/HOST:PORT; default %(default)s)")
    p.add_argument("--host", action="append", default=[],
                   help="a name or address workers and clients use to reach the coordinator "
                   "(in its certificate; repeatable)")
    p.add_argument("--prefix", default="folifarm", help="the farm's key prefix")
    a = p.parse_args(argv)
    if is_secure_dir(a.directory):
        raise SystemExit(f"{a.directory} already holds a set-up; use another directory")
    try:
        d = make_secure_dir(a.directory, a.listen, prefix=a.prefix, hosts=tuple(a.host))
    except FolifarmError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(f"secure set-up in {d}: router.json5 (coordinator), worker.json5, client.json5, "
          "ca.pem; keep the .key, users.txt and *.json5 files private")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
