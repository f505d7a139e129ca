"""Re-light figures of the README: a fresh render of an uploaded scene from submit to done, then
re-lights of one of its emitters from the cache (three colours, each timed from submit to done,
polling every 2 ms), through the service.

Usage: trirad serve --addr 127.0.0.1:PORT, then
    python3 docs/relight.py PORT SCENE.glb EMITTER [QUALITY]
EMITTER is a light name of the scene (GET /v1/scenes/{id} lists them); QUALITY defaults to
normal. Standard library only.
"""

import json
import sys
import time
import urllib.request

BASE = f"http://127.0.0.1:{sys.argv[1]}"


def get(path):
    return urllib.request.urlopen(BASE + path).read()


def post(path, data, content_type):
    req = urllib.request.Request(BASE + path, data=data, headers={"content-type": content_type})
    return json.load(urllib.request.urlopen(req))


def timed(body):
    t0 = time.perf_counter()
    rid = post("/v1/renders", json.dumps(body).encode(), "application/json")["id"]
    while True:
        v = json.loads(get(f"/v1/renders/{rid}"))
        if v["status"] in ("done", "failed", "cancelled"):
            return time.perf_counter() - t0, v
        time.sleep(0.002)


def main():
    scene = post("/v1/scenes", open(sys.argv[2], "rb").read(), "model/gltf-binary")["id"]
    emitter = sys.argv[3]
    quality = sys.argv[4] if len(sys.argv) > 4 else "normal"
    base = {"scene": scene, "width": 256, "height": 256, "quality": quality}
    dt, v = timed(base)
    t = v["stats"]["timings_s"]
    print(f"fresh {quality} 256x256: {dt:.2f} s submit to done ({v['status']}; refine {t['refine']:.2f} s, "
          f"gather {t['gather']:.2f} s, image {t['image']:.2f} s)")
    for colour in ([20, 16, 12], [4, 8, 16], [8, 8, 8]):
        dt, v = timed({**base, "lights": {emitter: colour}})
        t = v["stats"]["timings_s"]
        print(f"re-lit {emitter} {colour}: {dt * 1e3:.1f} ms submit to done ({v['status']}, cache "
              f"{v['stats']['cache']}; gather {t['gather'] * 1e3:.1f} ms, image {t['image'] * 1e3:.1f} ms)")


if __name__ == "__main__":
    main()
