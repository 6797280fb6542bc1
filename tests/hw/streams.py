"""Stream drivers and monitors for Amaranth simulator testbenches, with idle and back-pressure."""

from __future__ import annotations

import numpy as np


async def drive(ctx, port, items, put, *, idle: float = 0.0, seed: int = 0):
    """Send ``items`` on an In stream ``port``; ``put(ctx, item)`` sets the payload.

    With ``idle`` > 0, valid is dropped for a random share of cycles between items.
    """
    rng = np.random.default_rng(seed)
    for item in items:
        while idle and rng.random() < idle:
            ctx.set(port.valid, 0)
            await ctx.tick()
        put(ctx, item)
        ctx.set(port.valid, 1)
        await ctx.tick().until(port.ready)
    ctx.set(port.valid, 0)


async def collect(ctx, port, count, fields, out, *, backpressure: float = 0.0, seed: int = 1):
    """Receive ``count`` transfers on an Out stream ``port``, sampling ``fields`` at each transfer.

    With ``backpressure`` > 0, ready is dropped for a random share of cycles.
    Appends one tuple per transfer to ``out``.
    """
    rng = np.random.default_rng(seed)
    while len(out) < count:
        ready = not (backpressure and rng.random() < backpressure)
        ctx.set(port.ready, int(ready))
        valid, *vals = (await ctx.tick().sample(port.valid, *fields))[2:]
        if ready and valid:
            out.append(tuple(vals))
    ctx.set(port.ready, 0)
