"""``python -m legiq_torch.cli reproduce ...``: the ``legiq`` command (:func:`legiq_torch.cli.commands.main`)."""

import sys

from legiq_torch.cli.commands import main

sys.exit(main())
