"""``modelgen import-urdf``: an arm description from a URDF chain."""

from __future__ import annotations

import argparse
from typing import Any

from .options import add_command


def cmd_import_urdf(args: argparse.Namespace) -> int:
    from ..model.urdf import import_urdf_file

    written = import_urdf_file(args.urdf, args.flex, args.output, force=args.force,
                               tip=args.tip, base=args.base)
    print("\n".join(written.summary))
    return 0


def add_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``import-urdf``."""
    urdf = add_command(sub, "import-urdf", "turn the serial chain from a URDF link (base) to "
                                           "another (tip) into an arm description",
                       cmd_import_urdf, arm=False, force=False)
    urdf.add_argument("urdf", help="the robot's URDF file (meshes are never read)")
    urdf.add_argument("--tip", metavar="LINK",
                      help="the URDF link that ends the chain, its origin the end-effector "
                           "(needed when the tree has several end links; branches off the "
                           "chain are locked and their mass added to the link they hang on)")
    urdf.add_argument("--base", metavar="LINK",
                      help="the URDF link the chain starts from (default: the root link)")
    urdf.add_argument("--flex", metavar="FLEX.yaml",
                      help="which links are elastic, with EI, GJ and elastic lengths "
                           "(default: every link rigid)")
    urdf.add_argument("-o", "--output", required=True, metavar="ARM.yaml", help="file to write")
    urdf.add_argument("--force", action="store_true", help="overwrite an existing file")
    return [urdf]
