"""The ``uuv-gym`` subcommands and their shared toolkit.

Modules
-------
:mod:`uuv_gym.commands.cli`
    The ``uuv-gym`` command line (subcommand registry, one-line user errors with exit
    status 2, Ctrl-C with exit status 130). Also ``python -m uuv_gym``.
:mod:`uuv_gym.commands.bench`
    ``uuv-gym bench``, split into ``suites`` (built-in suites, TOML, validation),
    ``running`` (controller rows, bounded core batches), ``statistics`` (bootstrap) and
    ``report`` (results.json/csv/md, box plots).
:mod:`uuv_gym.commands.experiment`
    ``uuv-gym experiment``, split into ``config`` (TOML, validation, built-ins), ``runs``
    (hashed, resumable Ray tasks), ``stats`` (rliable), ``leaderboard`` and ``plots``.
:mod:`uuv_gym.commands.training`
    The SB3/SBX trainers shared by ``experiment`` and the ``baselines/`` scripts.
:mod:`uuv_gym.commands.reproduce`, :mod:`uuv_gym.commands.sweep`, :mod:`uuv_gym.commands.perf`
    ``uuv-gym reproduce``, ``uuv-gym sweep``, ``uuv-gym perf`` (with ``--soak``).
:mod:`uuv_gym.commands.report`
    Number formatting, percent changes, Markdown tables, CSV/JSON text, atomic writes and
    :class:`~uuv_gym.commands.report.UserError`.
:mod:`uuv_gym.commands.limits`
    The resource caps every command checks before allocating, and the paper duration.
:mod:`uuv_gym.commands.plots`
    The paper-style figures of ``reproduce`` and ``sweep`` (matplotlib).
:mod:`uuv_gym.commands.ray_engine`
    Ray as the distributed engine of ``bench --ray`` and ``experiment``.

Importing this package imports nothing else: the command line loads only the module of
the subcommand it runs.
"""
