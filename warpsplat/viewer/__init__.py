"""The browser viewer of maps and runs (viser): ``warpsplat view RUN``, and ``serve_mapper(mapper)`` for
a mapper running in this process."""


def serve_mapper(mapper, port: int = 8080, host: str = "127.0.0.1", interval: float = 2.0):
    """See :func:`warpsplat.viewer.live.serve_mapper`."""
    from .live import serve_mapper as serve

    return serve(mapper, port, host, interval)
