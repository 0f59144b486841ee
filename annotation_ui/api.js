// The annotation server's API (pipeline/annotation/server.py); every call carries the
// token when the page was opened with #token=... (ui_common/http.js).

import { ApiError, call } from "/common/http.js";

export { ApiError };

const ex = (library, id) =>
  `/api/libraries/${encodeURIComponent(library)}/exemplars/${encodeURIComponent(id)}`;

export const api = {
  libraries: () => call("GET", "/api/libraries"),
  queue: (library) => call("GET", `/api/libraries/${encodeURIComponent(library)}/exemplars`),
  exemplar: (library, id) => call("GET", ex(library, id)),
  image: (library, id, layer) => call("GET", `${ex(library, id)}/images/${layer}.png`),
  proposal: (library, id) => call("GET", `${ex(library, id)}/proposal`),
  spine: (library, id, annotation) => call("POST", `${ex(library, id)}/spine`, annotation),
  uv: (library, id, annotation) => call("POST", `${ex(library, id)}/uv`, annotation),
  save: (library, id, annotation) => call("PUT", `${ex(library, id)}/annotation`, annotation),
};
