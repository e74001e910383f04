"""The ``uuv-gym`` subcommands and their shared toolkit.

Modules
-------
:mod:`uuv_gym.commands.cli`
    The ``uuv-gym`` command line (subcommand registry, one-line user errors, Ctrl-C).
:mod:`uuv_gym.commands.report`
    Number formatting, percent changes, Markdown tables, CSV/JSON text, atomic writes and
    :class:`~uuv_gym.commands.report.UserError`.
:mod:`uuv_gym.commands.limits`
    The resource caps every command checks before allocating.
"""
