// The annotation server's API (pipeline/annotation/server.py). Every call carries the
// token when the page was opened with #token=... (the server prints that URL).

const token = (() => {
  const match = location.hash.match(/token=([^&]+)/);
  if (match) sessionStorage.setItem("token", decodeURIComponent(match[1]));
  return sessionStorage.getItem("token");
})();

export class ApiError extends Error {
  constructor(status, body) {
    super(body && body.error ? `${body.error}${body.fix ? "; " + body.fix : ""}` : `HTTP ${status}`);
    this.status = status;
    this.body = body;
  }
}

async function call(method, path, body) {
  const headers = {};
  if (token) headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const response = await fetch(path, {
    method,
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const type = response.headers.get("Content-Type") || "";
  if (!response.ok) {
    const payload = type.includes("json") ? await response.json() : null;
    throw new ApiError(response.status, payload);
  }
  return type.includes("json") ? response.json() : response.blob();
}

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
