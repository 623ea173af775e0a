"""``python -m legiq_torch.cli reproduce ...``: the ``legiq`` command (:func:`legiq_torch.cli.process_end.legiq`)."""

from legiq_torch.cli.process_end import legiq

legiq()
