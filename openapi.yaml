openapi: 3.1.0
info:
  title: trirad render service
  version: 0.1.0
  description: |
    Glossy and diffuse global illumination by hierarchical three-point transport.
    Scenes are glTF 2.0 files; renders are asynchronous jobs run on worker threads with a
    bounded queue. Solved hierarchies are cached by scene and refinement parameters: a render
    that changes only lights re-gathers without refining, one that changes only the camera or
    the image size redoes only the view. Every error is an RFC 9457 problem
    (`application/problem+json`). The sample scenes are registered at start under their names
    (for example `cornell`); they are read-only (`DELETE` is `403`). Finished renders expire
    after one hour, and at most 256 holding at most 1 GB of images are kept (oldest dropped
    first). Every limit (body size, input patches per scene, elements and triples per render,
    time per render, queue length, image side, finished renders) is the service's default here
    and may be lowered by its operator (`trirad serve --help`); a request over a limit gets a
    problem naming it. On SIGTERM queued renders are cancelled, running ones get a grace period
    to finish and are then cancelled, and new renders are refused with `503`. With a data folder
    (`trirad serve --data-dir`) uploaded scenes and renders survive a restart; a render cut off
    by one comes back `failed`. With API keys (`trirad serve --api-keys-file`) every route but
    `/healthz` wants `Authorization: Bearer KEY` (or `X-Api-Key: KEY`, or HTTP Basic with the
    key as the password, which is what a browser sends for the viewer) and answers `401`
    without a valid one; each key sees only the scenes and renders it made (another key's id
    answers `404` as an unknown one does), and the sample scenes, which it may not delete (`403`).
    Without keys (the default) no credentials are needed.
security:
  - {}
  - bearerKey: []
  - headerKey: []
  - basicKey: []
paths:
  /healthz:
    get:
      operationId: health
      summary: Liveness check (never wants a key).
      security: []
      responses:
        '200':
          description: The service is up.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status: {type: string, const: ok}
  /metrics:
    get:
      operationId: metrics
      summary: Prometheus metrics (text exposition format 0.0.4).
      description: |
        trirad_jobs{state}, trirad_queue_length, trirad_scenes, trirad_cache_bytes,
        trirad_cache_entries, trirad_finished_bytes, trirad_cache_hits_total, trirad_cache_misses_total,
        trirad_cache_evictions_total, trirad_rejected_total, trirad_mesh_pictures_total,
        trirad_views_reused_total and the
        trirad_solve_seconds histogram.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200':
          description: Metrics.
          content:
            text/plain:
              schema: {type: string}
  /openapi.yaml:
    get:
      operationId: openapi
      summary: This description.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200':
          description: The OpenAPI document, YAML text (a mapping once parsed).
          content:
            application/yaml:
              schema: {type: object}
  /:
    parameters:
      - {name: If-None-Match, in: header, required: false, schema: {type: string}}
    get:
      operationId: viewer
      summary: The browser viewer (HTML; its scripts and style under /viewer/).
      description: |
        Pick or upload a scene, render it with live progress, re-light it with a slider per
        light and orbit its camera from the cache, compare two renders, download PNG, EXR and
        stats. Files are embedded in the binary and sent with `Cache-Control: no-cache` and an
        `ETag` of their content.
      responses:
        '200':
          description: The page.
          headers:
            ETag: {schema: {type: string}}
            Cache-Control: {schema: {type: string}}
          content:
            text/html:
              schema: {type: string}
        '304': {$ref: '#/components/responses/NotModified'}
        '401': {$ref: '#/components/responses/Unauthorized'}
  /viewer/{file}:
    parameters:
      - {name: file, in: path, required: true, schema: {type: string, enum: [app.js, api.js, orbit.js, style.css]}}
      - {name: If-None-Match, in: header, required: false, schema: {type: string}}
    get:
      operationId: viewerFile
      summary: A script (JavaScript module) or the style sheet of the viewer.
      responses:
        '200':
          description: The file.
          headers:
            ETag: {schema: {type: string}}
            Cache-Control: {schema: {type: string}}
          content:
            text/javascript:
              schema: {type: string}
            text/css:
              schema: {type: string}
        '304': {$ref: '#/components/responses/NotModified'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
  /viewer/scenes/{id}/camera:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      operationId: viewerCamera
      summary: A scene's default camera as a look-at, the viewer's start for orbiting.
      description: |
        `target` is on the view axis at the depth of the scene's centre; the object fits a
        render's `camera` as it is.
      responses:
        '200':
          description: The camera.
          content:
            application/json:
              schema:
                type: object
                required: [position, target, up, yfov_deg]
                properties:
                  position: {$ref: '#/components/schemas/Vec3'}
                  target: {$ref: '#/components/schemas/Vec3'}
                  up: {$ref: '#/components/schemas/Vec3'}
                  yfov_deg: {type: number, minimum: 0, maximum: 180}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
  /v1/scenes:
    get:
      operationId: listScenes
      summary: List registered scenes.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200':
          description: Every scene, sorted by id.
          content:
            application/json:
              schema:
                type: object
                required: [scenes]
                properties:
                  scenes:
                    type: array
                    items:
                      type: object
                      required: [id, sample, input_patches]
                      properties:
                        id: {type: string}
                        sample: {type: boolean}
                        input_patches: {type: integer, minimum: 0}
    post:
      operationId: uploadScene
      summary: Upload a glTF 2.0 scene (JSON with embedded data URIs, or GLB).
      description: |
        The file never reaches the filesystem: external `uri`s are refused. An absent content
        type is accepted and sniffed. The same bytes uploaded again by the same caller are the
        same scene (`200` with it). `name` registers the scene under that id.
      parameters:
        - name: name
          in: query
          required: false
          description: The scene's id; 1 to 64 letters, digits, `.`, `_` or `-`, not starting with `.`.
          schema: {type: string, minLength: 1, maxLength: 64, pattern: '^[A-Za-z0-9_-][A-Za-z0-9._-]*$'}
      requestBody:
        required: true
        content:
          model/gltf+json:
            schema: {type: string, format: binary}
          application/json:
            schema: {type: object}
          model/gltf-binary:
            schema: {type: string, format: binary}
          application/octet-stream:
            schema: {type: string, format: binary}
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200':
          description: The same file was uploaded before by this caller; its scene.
          headers:
            Location:
              description: /v1/scenes/{id}
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Scene'}
        '409':
          description: "`name` is taken by a scene with other content."
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '201':
          description: Imported.
          headers:
            Location:
              description: /v1/scenes/{id}
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Scene'}
          links:
            get: {operationId: getScene, parameters: {id: '$response.body#/id'}}
            delete: {operationId: deleteScene, parameters: {id: '$response.body#/id'}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /v1/scenes/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      operationId: getScene
      summary: Describe a scene, with the light names renders may override.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200':
          description: The scene.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Scene'}
        '404': {$ref: '#/components/responses/NotFound'}
    delete:
      operationId: deleteScene
      summary: Forget an uploaded scene; finished renders keep their copy. Samples are read-only.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '204':
          description: Deleted.
        '404': {$ref: '#/components/responses/NotFound'}
        '403':
          description: A sample scene (read-only), or, with API keys, a scene shared by every key.
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '409':
          description: A queued or running render uses the scene; the detail names the renders.
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
  /v1/renders:
    get:
      operationId: listRenders
      summary: List render jobs, newest first.
      parameters:
        - {name: limit, in: query, required: false, description: Most renders to list (default 100)., schema: {type: integer, minimum: 1, maximum: 1000}}
        - name: cursor
          in: query
          required: false
          description: The `next` of the page before.
          schema: {type: string, pattern: '^r[0-9]{1,18}(-[0-9a-f]{0,16})?$'}
        - name: status
          in: query
          required: false
          schema: {type: string, enum: [queued, running, done, failed, cancelled]}
        - {name: scene, in: query, required: false, description: Only renders of this scene., schema: {type: string}}
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '200':
          description: At most `limit` jobs not yet expired, newest first.
          content:
            application/json:
              schema:
                type: object
                required: [renders, next]
                properties:
                  renders:
                    type: array
                    items: {$ref: '#/components/schemas/RenderStatus'}
                  next:
                    description: The cursor of the next page; null on the last.
                    type: [string, 'null']
    post:
      operationId: createRender
      summary: Submit a render job.
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/RenderRequest'}
            example: {scene: cornell, width: 32, height: 32, quality: draft}
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '202':
          description: Queued.
          headers:
            Location:
              description: /v1/renders/{id}
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/RenderStatus'}
          links:
            status: {operationId: getRender, parameters: {id: '$response.body#/id'}}
            cancel: {operationId: cancelRender, parameters: {id: '$response.body#/id'}}
            postCancel: {operationId: postCancelRender, parameters: {id: '$response.body#/id'}}
            png: {operationId: getImagePng, parameters: {id: '$response.body#/id'}}
            exr: {operationId: getImageExr, parameters: {id: '$response.body#/id'}}
            mesh: {operationId: getMeshPng, parameters: {id: '$response.body#/id'}}
            events: {operationId: getRenderEvents, parameters: {id: '$response.body#/id'}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '413': {$ref: '#/components/responses/PayloadTooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '422':
          description: >-
            The request names an unknown scene or a light the scene does not have (the detail
            lists its names), or its camera is degenerate (target on the position, up along the
            view).
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '429':
          description: The queue is full.
          headers:
            Retry-After:
              description: Seconds to wait.
              schema: {type: integer}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
  /v1/renders/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      operationId: getRender
      summary: Status, progress and (once done) statistics of a job.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200':
          description: The status.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/RenderStatus'}
        '404': {$ref: '#/components/responses/NotFound'}
    delete:
      operationId: cancelRender
      summary: Delete a job, its record and its images, cancelling it if it still runs.
      description: |
        A queued job is cancelled at once, a running one stops within a second. From then on
        every route of the render answers `404`.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '204':
          description: Deleted.
        '404': {$ref: '#/components/responses/NotFound'}
  /v1/renders/{id}/cancel:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    post:
      operationId: postCancelRender
      summary: Cancel a job, keeping its record.
      description: |
        A queued job is cancelled at once, a running one stops within a second (its status says
        `running` until then); a finished job is left as it is. No body is read. The job stays
        readable (`cancelled`, the reason in `error`) until it expires.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '202':
          description: The status after the request.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/RenderStatus'}
        '404': {$ref: '#/components/responses/NotFound'}
  /v1/renders/{id}/image.png:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
      - {name: If-None-Match, in: header, required: false, schema: {type: string}}
    get:
      operationId: getImagePng
      summary: The image, sRGB 8-bit PNG.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200': {$ref: '#/components/responses/Png'}
        '304': {$ref: '#/components/responses/NotModified'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409': {$ref: '#/components/responses/NotDone'}
  /v1/renders/{id}/image.exr:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
      - {name: If-None-Match, in: header, required: false, schema: {type: string}}
    get:
      operationId: getImageExr
      summary: The image, linear radiance, 32-bit float OpenEXR.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200':
          description: The image.
          headers:
            ETag: {schema: {type: string}}
            Cache-Control: {schema: {type: string}}
          content:
            image/x-exr:
              schema: {type: string, format: binary}
        '304': {$ref: '#/components/responses/NotModified'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409': {$ref: '#/components/responses/NotDone'}
  /v1/renders/{id}/mesh.png:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
      - {name: If-None-Match, in: header, required: false, schema: {type: string}}
    get:
      operationId: getMeshPng
      summary: The element mesh drawn over the image (PNG), drawn on the first request and kept.
      description: |
        While the render's hierarchy is still cached this costs one ray per pixel; once it was
        evicted, the hierarchy is solved again (as long as the render took), bounded by the time
        limit per render.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200': {$ref: '#/components/responses/Png'}
        '304': {$ref: '#/components/responses/NotModified'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409': {$ref: '#/components/responses/NotDone'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /v1/renders/{id}/events:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      operationId: getRenderEvents
      summary: Status updates as server-sent events.
      description: |
        One `status` event (data: a RenderStatus as JSON) at once and one per change (phase,
        1% of progress, state); the stream ends after the terminal state.
      responses:
        '401': {$ref: '#/components/responses/Unauthorized'}
        '200':
          description: The event stream.
          content:
            text/event-stream:
              schema:
                description: One server-sent event; its data is a RenderStatus as JSON.
                type: object
                required: [event, data]
                properties:
                  event: {type: string, const: status}
                  data:
                    type: string
                    contentMediaType: application/json
                    contentSchema: {$ref: '#/components/schemas/RenderStatus'}
        '404': {$ref: '#/components/responses/NotFound'}
components:
  securitySchemes:
    bearerKey:
      type: http
      scheme: bearer
      description: 'An API key of `--api-keys-file`, as `Authorization: Bearer KEY`.'
    headerKey:
      type: apiKey
      in: header
      name: X-Api-Key
      description: 'The same key, as `X-Api-Key: KEY`.'
    basicKey:
      type: http
      scheme: basic
      description: 'The same key as the Basic password (any user name), or as the user name with an empty password: what a browser sends after the prompt the `401` asks for.'
  responses:
    Unauthorized:
      description: API keys are configured and the request has none, or one that is not valid.
      headers:
        WWW-Authenticate:
          description: 'Two challenges: `Bearer realm="trirad"` (with `error="invalid_token"` for a wrong key), then `Basic realm="trirad", charset="UTF-8"` for browsers.'
          schema: {type: string}
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    BadRequest:
      description: Malformed JSON, an unknown field, a parameter out of range or a broken glTF file; the detail names it.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    NotFound:
      description: No such scene, render or route.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    NotDone:
      description: >-
        The render is queued, running, failed or cancelled (for mesh.png also: restored after a
        restart whose scene was deleted, so the mesh cannot be drawn).
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    PayloadTooLarge:
      description: The body is larger than the limit (64 MB by default), or the uploaded scene has more input patches than the limit (200000 by default).
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    UnsupportedMediaType:
      description: The content type is not accepted by this route.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Unavailable:
      description: >-
        The service is shutting down, the work passed the time limit, or (with a data folder)
        the scene or render could not be written to disk; retry later (elsewhere).
      headers:
        Retry-After:
          description: Seconds to wait.
          schema: {type: integer}
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    NotModified:
      description: The client's copy (If-None-Match) is current.
      headers:
        ETag: {schema: {type: string}}
        Cache-Control: {schema: {type: string}}
    Png:
      description: The image.
      headers:
        ETag: {schema: {type: string}}
        Cache-Control: {schema: {type: string}}
      content:
        image/png:
          schema: {type: string, format: binary}
  schemas:
    Problem:
      type: object
      required: [type, title, status, detail]
      properties:
        type: {type: string}
        title: {type: string}
        status: {type: integer}
        detail: {type: string}
    Rgb:
      description: Linear RGB radiance (single precision, so at most 1e38).
      type: array
      items: {type: number, minimum: 0, maximum: 1.0e+38}
      minItems: 3
      maxItems: 3
    Vec3:
      description: A point or direction, each coordinate within ±1e12.
      type: array
      items: {type: number, minimum: -1.0e+12, maximum: 1.0e+12}
      minItems: 3
      maxItems: 3
    Scene:
      type: object
      required: [id, sample, input_patches, materials, lights, punctual_lights, degenerate_dropped, warnings]
      properties:
        id: {type: string}
        sample: {type: boolean}
        input_patches: {type: integer, minimum: 0}
        materials:
          type: array
          items: {type: string}
        lights:
          description: Emitters; `material` or any of `nodes` may be used as a key of a render's `lights`.
          type: array
          items:
            type: object
            required: [material, nodes, emission]
            properties:
              material: {type: string}
              nodes:
                type: array
                items: {type: string}
              emission: {$ref: '#/components/schemas/Rgb'}
        punctual_lights:
          description: >-
            KHR_lights_punctual lights; `name` or `node` may be used as a key of a render's
            `lights`, with the intensity in W/sr (point, spot) or W/m² (directional), converted
            from the file's candela and lux at 683 lm/W.
          type: array
          items:
            type: object
            required: [name, node, type, intensity]
            properties:
              name: {type: string}
              node: {type: string}
              type: {type: string, enum: [point, spot, directional]}
              intensity: {$ref: '#/components/schemas/Rgb'}
        degenerate_dropped: {type: integer, minimum: 0}
        warnings:
          type: array
          items: {type: string}
    RenderRequest:
      type: object
      additionalProperties: false
      required: [scene]
      properties:
        scene: {type: string, description: A scene id.}
        width: {type: integer, minimum: 1, maximum: 4096, default: 256}
        height: {type: integer, minimum: 1, maximum: 4096, default: 256}
        quality: {type: string, enum: [draft, normal, high], default: normal}
        solver:
          description: Overrides of the quality preset.
          type: object
          additionalProperties: false
          properties:
            feps: {type: number, minimum: 1.0e-30, maximum: 1.0e+30}
            seps: {type: number, minimum: 1.0e-30, maximum: 1.0e+30}
            aeps: {type: number, minimum: 1.0e-12, maximum: 1}
            max_iterations: {type: integer, minimum: 1, maximum: 100000}
            visibility_rays: {type: integer, minimum: 1, maximum: 1024}
            seed: {type: integer, minimum: 0, maximum: 9007199254740991}
        lights:
          description: >-
            New strengths by name: emitted radiance by emitting material or node name, a punctual
            light's intensity by light or node name, the sky's radiance by `sky` (both parts),
            `sky_zenith` or `sky_horizon`. Only emission changes: a cached hierarchy re-gathers.
          type: object
          additionalProperties: {$ref: '#/components/schemas/Rgb'}
        sky:
          description: >-
            An environment radiance every ray leaving the scene sees (none by default): one
            radiance, or a zenith and a horizon radiance, linear in the direction's height between
            them and the horizon's below. Its colour re-lights from the cache.
          oneOf:
            - {$ref: '#/components/schemas/Rgb'}
            - type: object
              additionalProperties: false
              required: [zenith, horizon]
              properties:
                zenith: {$ref: '#/components/schemas/Rgb'}
                horizon: {$ref: '#/components/schemas/Rgb'}
        importance:
          description: >-
            `view` refines for this render's camera: what it cannot see, by the eye, through a
            glossy reflector or by one diffuse bounce, stays coarse. The hierarchy is then cached
            for that camera and image shape; `off` refines for any camera.
          type: string
          enum: ['off', view]
          default: 'off'
        exposure:
          description: Exposure of image.png in stops (radiance times 2^exposure before the clamp); image.exr stays linear.
          type: number
          minimum: -40
          maximum: 40
          default: 0
        camera:
          description: A look-at in the glTF file's world coordinates (as the viewer's camera route gives it).
          type: object
          additionalProperties: false
          required: [position, target]
          properties:
            position: {$ref: '#/components/schemas/Vec3'}
            target: {$ref: '#/components/schemas/Vec3'}
            up: {$ref: '#/components/schemas/Vec3'}
            yfov_deg: {type: number, minimum: 0.01, maximum: 179.9}
    RenderStatus:
      type: object
      required: [id, scene, status, progress, stats, error, request, created, started, finished]
      properties:
        id: {type: string}
        scene: {type: string}
        status: {type: string, enum: [queued, running, done, failed, cancelled]}
        progress:
          type: object
          required: [phase, fraction]
          properties:
            phase: {type: string, enum: [queued, load, refine, gather, image]}
            fraction:
              description: Of the whole job; never decreases.
              type: number
              minimum: 0
              maximum: 1
            pass: {description: The refinement pass while refining or gathering., type: integer, minimum: 1}
        stats:
          oneOf:
            - type: 'null'
            - {$ref: '#/components/schemas/Stats'}
        error: {type: [string, 'null']}
        request:
          description: The render request as submitted (null for a record kept before requests were).
          type: [object, 'null']
        created: {description: When it was submitted (RFC 3339)., type: [string, 'null'], format: date-time}
        started: {description: When a worker took it (RFC 3339)., type: [string, 'null'], format: date-time}
        finished: {description: When it reached a terminal state (RFC 3339)., type: [string, 'null'], format: date-time}
    Stats:
      description: The statistics contract of docs/CONTRACTS.md ("Statistics contract").
      type: object
      required: [input_patches, patches, elements, triples, potential_triples, links_by_kind, eye_triples,
                 clusters, cluster_links, ray_links, iterations, residual, degenerate_dropped, timings_s, cache, peak_mb, warnings]
      properties:
        input_patches: {type: integer}
        patches: {type: integer}
        elements: {type: integer}
        triples: {type: integer}
        potential_triples: {type: number}
        links_by_kind:
          type: object
          required: [glossy, lambertian]
          properties:
            glossy: {type: integer}
            lambertian: {type: integer}
        eye_triples: {type: integer}
        clusters:
          type: integer
          description: Clusters in the tree over the input polygons (clustering, README How it works).
        cluster_links:
          type: integer
          description: Links with a cluster at one end or both (part of links_by_kind.lambertian).
        ray_links:
          type: integer
          description: Rays kept as links by the elements of clustered surfaces (README How it works).
        iterations: {type: integer}
        residual: {type: number}
        degenerate_dropped: {type: integer}
        importance:
          type: string
          enum: ['off', view]
          description: Whether refinement weighed receivers by this render's camera (RenderRequest.importance).
        timings_s:
          type: object
          required: [load, refine, gather, image, total]
          properties:
            load: {type: number}
            refine: {type: number}
            gather: {type: number}
            image: {type: number}
            total: {type: number}
        cache: {type: string, enum: [hit, miss]}
        peak_mb: {type: number}
        warnings:
          type: array
          items: {type: string}
