"""The command-line tools of the engine side, one module each with ``main(argv) -> exit code``.

======================  =============================  ===========================================
console script          module                         in a checkout
======================  =============================  ===========================================
``retherm-launch``      :mod:`retherm.cli.launch`      ``tools/launch.py`` (checks the host first:
                                                       ``--allow-unfit-host`` on a VM)
``retherm-check-host``  :mod:`retherm.cli.check_host`  ``tools/check_host.py``
``retherm-shot``        :mod:`retherm.cli.shot`        ``tools/shot.py``
``retherm-monitor``     :mod:`retherm.cli.monitor`     ``tools/monitor.py``
``retherm-gen-data``    :mod:`retherm.cli.gen_data`    ``tools/gen_data.py``
``retherm-engine``,     :mod:`retherm.cli.binaries`    ``build/retherm-engine``,
``retherm-plant``                                      ``build/retherm-plant``
======================  =============================  ===========================================

The others are in their subpackages: ``retherm-identify``
(:mod:`retherm.sysid.cli`), ``retherm-synth`` (:mod:`retherm.synthesis.cli`),
``retherm-campaign`` (:mod:`retherm.campaign.cli`) and ``retherm-report``
(:mod:`retherm.campaign.report`). Every one also runs as ``python -m <module>``.
"""
