// What both pages (annotation, studio) need to call their server: the token, one error
// type, and a fetch that turns an error answer into it. The token comes from the URL the
// server printed (#token=...) and stays for the tab.

export const token = (() => {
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

// The answer to METHOD PATH (a JSON body when given), or an ApiError.
export async function request(method, path, body) {
  const headers = {};
  if (token) headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const response = await fetch(path, {
    method,
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  if (!response.ok) {
    const type = response.headers.get("Content-Type") || "";
    throw new ApiError(response.status, type.includes("json") ? await response.json() : null);
  }
  return response;
}

// The answer's JSON, or its bytes as a Blob.
export async function call(method, path, body) {
  const response = await request(method, path, body);
  const type = response.headers.get("Content-Type") || "";
  return type.includes("json") ? response.json() : response.blob();
}
