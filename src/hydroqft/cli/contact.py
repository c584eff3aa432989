"""``hydroqft contact certify``: the contact task's stability certificate.

Exit codes: 0 certified, 1 not certified (a member of a mode's family has an unstable
sampled loop), 2 bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from hydroqft.cli.common import Parser, clean, heartbeat, rig

#: exit code of a certificate that does not hold
NOT_CERTIFIED = 1


def _box(args: argparse.Namespace, base: Any) -> Any:
    if not args.box:
        return None
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.params.uncertainty import load_box

    box = load_box(args.box)
    if args.box_about_rig:
        box = box.centred_on(base if base is not None else ActuatorParameters.default())
    return box


def no_contact_warnings(j: dict[str, Any]) -> list[str]:
    """A warning when the scenario's runs never touched the environment: the certificate's
    transition section is empty, so the switch events were not checked.

    Parameters
    ----------
    j : dict
        :meth:`~hydroqft.contact.certificate.report.ContactCertificate.to_json`.

    Returns
    -------
    list of str
        Zero or one line.
    """
    if not j.get("dwell") or any(j.get("transition", {}).values()):
        return []
    return [f"no run of {j.get('configured', {}).get('scenario', 'the scenario')} touched "
            "the environment (no contact events), so no switch event was checked; move the "
            "position set-point past x_star or the spring towards the piston"]


def cmd_contact_certify(args: argparse.Namespace) -> int:
    from hydroqft.contact.certificate.report import certify_contact

    base = rig(args.config)
    box = _box(args, base)
    with heartbeat(f"certifying {args.scenario}", enabled=not args.json):
        cert = certify_contact(args.scenario, params=base, controllers=args.controllers,
                               box=box, bounce=not args.no_bounce)
    j = cert.to_json()
    warnings = no_contact_warnings(j)
    j = {**j, "warnings": warnings}
    for line in warnings:
        print(f"hydroqft: warning: {line}", file=sys.stderr)
    seen: set[str] = set()
    for line in j["overrides"]:
        if line not in seen:
            seen.add(line)
            print(f"hydroqft: note: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(clean(j), indent=2))
    else:
        for line in cert.summary_lines():
            print(line)
    return 0 if cert.certified else NOT_CERTIFIED


def add_parser(sub: Any) -> None:
    """Add ``contact`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("contact", help="contact task: stability certificate (Sec. 6.2.3)")
    csub = p.add_subparsers(dest="contact_command", parser_class=Parser, required=True)
    q = csub.add_parser("certify", help="Lyapunov certificates per mode over the rig's "
                        "linearized family, transition checks, dwell time for any contact "
                        "sequence; exit 0 certified, 1 not certified, 2 bad input")
    q.add_argument("--config", help="TOML file of actuator parameters (your rig); the "
                   "scenario's own values go on top (each one a note on stderr)")
    q.add_argument("--scenario", default="table6.1", help="contact scenario whose operating "
                   "points, controllers, switching and contact events are checked "
                   "(default table6.1)")
    q.add_argument("--controllers", metavar="FILE", help="controllers file (JSON of `qft "
                   "design --out`, the shaper or reproduce) certified instead of the "
                   "scenario's; its sample_rate_hz must be the rig's f_samp")
    q.add_argument("--box", help="uncertainty box (built-in name or TOML) whose vertices "
                   "are the family's parameter points, applied to the rig (default: the "
                   "rig's own values and the scenario's k_e)")
    q.add_argument("--box-about-rig", action="store_true", help="the box's relative ranges "
                   "centred on the rig's own values (UncertaintyBox.centred_on)")
    q.add_argument("--no-bounce", action="store_true", help="skip the bouncing validation")
    q.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    q.set_defaults(func=cmd_contact_certify)
