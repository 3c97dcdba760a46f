"""``lsn spec``: a preset's spec (model, loss or filter) as JSON, or the JSON schema."""

from __future__ import annotations

import argparse
import json

from lsn.commands import UsageError

NAME = "spec"
HELP = "print a preset's spec (model, loss or filter) as JSON"
EXAMPLE = "lsn spec lidarstereonet-lite > my_model.json\nlsn spec --schema > model.schema.json"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", nargs="?", help="preset name (see 'lsn list') or a JSON spec file")
    parser.add_argument("--schema", action="store_true",
                        help="print the JSON schema of model specs instead")


def run(args: argparse.Namespace) -> int:
    import lsn
    from lsn.build import filter_spec, loss_spec, model_spec
    from lsn.config.modelspec import ModelSpec
    from lsn.config.spec import json_schema

    if args.schema:
        print(json.dumps(json_schema(ModelSpec), indent=2))
        return 0
    if args.name is None:
        raise UsageError("lsn spec: give a preset name (see 'lsn list') or --schema")
    kinds = ((lsn.MODEL_PRESETS, model_spec), (lsn.LOSS_PRESETS, loss_spec),
             (lsn.FILTER_PRESETS, filter_spec))
    for presets, resolve in kinds:
        if args.name in presets:
            print(resolve(args.name).model_dump_json(indent=2))
            return 0
    print(model_spec(args.name).model_dump_json(indent=2))
    return 0
