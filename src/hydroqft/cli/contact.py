"""``hydroqft contact certify``: the contact task's stability certificate."""

from __future__ import annotations

import argparse
import json
from typing import Any

from hydroqft.cli.common import Parser, clean


def cmd_contact_certify(args: argparse.Namespace) -> int:
    from hydroqft.contact.certificate.report import certify_contact
    from hydroqft.params.actuator import ActuatorParameters

    base = ActuatorParameters.from_toml(args.config) if args.config else None
    cert = certify_contact(params=base, scenario=args.scenario, bounce=not args.no_bounce)
    j = cert.to_json()
    if args.json:
        print(json.dumps(clean(j), indent=2))
        return 0
    for name in ("position", "force"):
        m = j["modes"][name]
        common = (f"common P, rho = {m['common']['rho']:.5f}" if m["common"]["feasible"]
                  else "no common P (per-member P only)")
        print(f"{name}: {m['n_members']} members, max |z| = {m['max_spectral_radius']:.5f}, "
              f"{common}, decay {m['decay_rate']:.3g} 1/s")
    for name, d in j["dwell"].items():
        print(f"dwell ({name}): {d['dwell_samples']} samples in force mode (rate/jump "
              f"bound {d['rate_jump_dwell_samples']}; worst pair by LMI "
              f"{d['worst_pair_lmi_dwell_samples']}; periodic switching diverges up to "
              f"{d['brute_force'].get('longest_divergent_force_samples')})")
    c = j["configured"]
    print(f"{c['scenario']} ({c['switch']}): configured {c['configured_samples']} samples -> "
          f"{'covered' if c['covered'] else 'NOT covered'}")
    for label, evs in j["transition"].items():
        for e in evs:
            print(f"  {label} t={e['time']:.3f} s: Filippov {e['filippov_unique']}, "
                  f"nu = {e['nu']:.4g}, hull < 0: {e['hull_negative']}")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``contact`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("contact", help="contact task: stability certificate (Sec. 6.2.3)")
    csub = p.add_subparsers(dest="contact_command", parser_class=Parser, required=True)
    q = csub.add_parser("certify", help="Lyapunov certificates per mode, transition checks, "
                        "dwell time for any contact sequence")
    q.add_argument("--config", help="TOML file of actuator parameters (your rig)")
    q.add_argument("--scenario", default="table6.1", help="contact scenario whose switching "
                   "and contact events are checked (default table6.1)")
    q.add_argument("--no-bounce", action="store_true", help="skip the bouncing validation")
    q.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    q.set_defaults(func=cmd_contact_certify)
