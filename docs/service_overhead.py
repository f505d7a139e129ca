"""Service figures of the README: a fresh and a re-lit render of the Cornell box (normal,
256x256) from submit to done, the first and second mesh.png request, and the median request
overhead of a cached draft 64x64 render over 30 (polling every 2 ms).

Usage: trirad serve --addr 127.0.0.1:PORT, then python3 docs/service_overhead.py PORT
(on a fresh service: the first render must be a cache miss).
"""

import json
import statistics
import sys
import time
import urllib.request

BASE = f"http://127.0.0.1:{sys.argv[1] if len(sys.argv) > 1 else 8080}"


def get(path):
    return urllib.request.urlopen(BASE + path).read()


def submit(body):
    req = urllib.request.Request(
        BASE + "/v1/renders", data=json.dumps(body).encode(), headers={"content-type": "application/json"}
    )
    return json.load(urllib.request.urlopen(req))["id"]


def timed(body):
    t0 = time.perf_counter()
    rid = submit(body)
    while True:
        v = json.loads(get(f"/v1/renders/{rid}"))
        if v["status"] in ("done", "failed", "cancelled"):
            return time.perf_counter() - t0, rid, v
        time.sleep(0.002)


def main():
    normal = {"scene": "cornell", "width": 256, "height": 256, "quality": "normal"}
    dt, rid, v = timed(normal)
    print(f"fresh normal 256: {dt:.3f} s submit to done, cache {v['stats']['cache']}")
    for which in ("first", "second"):
        t0 = time.perf_counter()
        get(f"/v1/renders/{rid}/mesh.png")
        print(f"mesh.png {which} request: {(time.perf_counter() - t0) * 1e3:.1f} ms")
    dt, _, v = timed({**normal, "lights": {"light": [10, 10, 10]}})
    print(f"re-lit normal 256: {dt:.3f} s submit to done, cache {v['stats']['cache']}")
    draft = {"scene": "cornell", "width": 64, "height": 64, "quality": "draft"}
    timed(draft)
    runs = [timed(draft)[0] for _ in range(30)]
    print(f"cached draft 64x64: median {statistics.median(runs) * 1e3:.2f} ms submit to done over 30")


if __name__ == "__main__":
    main()
