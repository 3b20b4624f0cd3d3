"""The operator console: the engine live in a web page (``retherm-console``, ``tools/console.py``).

- :mod:`retherm.console.bridge`: the LCM side, in a thread (an EngineClient);
- :mod:`retherm.console.state`: what the console knows of the engine, the messages of the page;
- :mod:`retherm.console.shots`: the table of shots and their CSV;
- :mod:`retherm.console.requests`: the checks of the page's requests;
- :mod:`retherm.console.access`: the access token;
- :mod:`retherm.console.hub`: the fan-out to the pages;
- :mod:`retherm.console.app`: the Starlette application; :mod:`retherm.console.cli`: the command.

See docs/console.md.
"""
