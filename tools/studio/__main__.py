"""``python -m tools.studio [--host H] [--port P] [--out-dir DIR]``: serve the studio, print its URL."""

from __future__ import annotations

import argparse
import logging
import signal
import sys


def main(argv: list[str] | None = None) -> int:
    from tools import studio
    from tools.studio.engine import Bench
    from tools.studio.server import make_server

    p = argparse.ArgumentParser(prog="studio", description=studio.__doc__.split("\n\n")[0])
    p.add_argument(
        "--host", default="127.0.0.1", help="address to serve on (0.0.0.0 exposes it; default 127.0.0.1)"
    )
    p.add_argument("--port", type=int, default=8765, help="TCP port (0 = any free one; default 8765)")
    p.add_argument(
        "--out-dir", default="out/studio", help="where flights, reports and uploads go (out/studio)"
    )
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv: every request)")
    a = p.parse_args(argv)
    if not 0 <= a.port <= 65535:
        p.error(f"--port must be in 0..65535, got {a.port}")
    level = logging.WARNING if a.verbose == 0 else logging.INFO if a.verbose == 1 else logging.DEBUG
    logging.basicConfig(level=level, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
    try:
        server = make_server(Bench(a.out_dir), a.host, a.port)
    except OSError as e:
        print(f"studio: cannot serve on {a.host}:{a.port}: {e.strerror or e}", file=sys.stderr)
        return 2
    print(f"studio: serving on {server.url}  (Ctrl-C to stop)", flush=True)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        pass
    finally:
        server.closing = True
        server.bench.close()
        server.server_close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
