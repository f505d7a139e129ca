//! Answers checked against `openapi.yaml`: the status is documented for the route and method,
//! the content type is documented for that status, every documented response header is sent,
//! and a JSON body validates against its schema (JSON Schema 2020-12, as OpenAPI 3.1 says, with
//! `$ref`s into `components` resolved in place).

use serde_json::{json, Value};

/// The parsed description.
pub struct Spec {
    doc: Value,
}

/// What one answer was, for [`Spec::check`].
pub struct Answer<'a> {
    /// HTTP status.
    pub status: u16,
    /// The `content-type` header, if any.
    pub content_type: Option<&'a str>,
    /// Names (lowercase) of the headers sent.
    pub headers: Vec<String>,
    /// The body.
    pub body: &'a [u8],
}

impl Spec {
    /// Parse `openapi.yaml` as served.
    pub fn load() -> Spec {
        let doc: Value = serde_yaml::from_str(trirad::service::OPENAPI_YAML).expect("openapi.yaml parses");
        Spec { doc }
    }

    /// Every (path template, method) the description lists.
    pub fn operations(&self) -> Vec<(String, String)> {
        let mut out = Vec::new();
        for (path, item) in self.doc["paths"].as_object().into_iter().flatten() {
            for method in ["get", "put", "post", "delete", "patch"] {
                if item.get(method).is_some() {
                    out.push((path.clone(), method.to_uppercase()));
                }
            }
        }
        out
    }

    fn resolve<'a>(&'a self, v: &'a Value) -> &'a Value {
        match v.get("$ref").and_then(Value::as_str) {
            Some(r) => {
                let pointer = r.trim_start_matches('#');
                self.doc.pointer(pointer).unwrap_or_else(|| panic!("openapi.yaml: dangling $ref {r}"))
            }
            None => v,
        }
    }

    /// A validator for `schema`, whose `$ref`s point into this document's `components`.
    fn validator(&self, schema: &Value) -> jsonschema::Validator {
        let wrapped = json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "allOf": [schema],
            "components": self.doc["components"],
        });
        jsonschema::draft202012::new(&wrapped).unwrap_or_else(|e| panic!("openapi.yaml: bad schema: {e}"))
    }

    /// Validate `value` against the component schema `name`.
    pub fn validate_component(&self, name: &str, value: &Value) -> Result<(), String> {
        let schema = json!({"$ref": format!("#/components/schemas/{name}")});
        self.validate(&schema, value).map_err(|e| format!("{name}: {e}"))
    }

    fn validate(&self, schema: &Value, value: &Value) -> Result<(), String> {
        let validator = self.validator(schema);
        let errors: Vec<String> =
            validator.iter_errors(value).map(|e| format!("{e} at {}", e.instance_path())).collect();
        if errors.is_empty() {
            Ok(())
        } else {
            Err(format!("{} in {value}", errors.join("; ")))
        }
    }

    /// Check one answer of `method path` (`path` a template of the description, such as
    /// `/v1/renders/{id}`); returns the JSON body when there is one.
    pub fn check(&self, path: &str, method: &str, a: &Answer) -> Result<Option<Value>, String> {
        let here = format!("{method} {path} -> {}", a.status);
        let op = self.doc["paths"]
            .get(path)
            .and_then(|p| p.get(method.to_lowercase()))
            .ok_or_else(|| format!("{method} {path} is not in openapi.yaml"))?;
        let responses = &op["responses"];
        let resp = responses
            .get(a.status.to_string())
            .or_else(|| responses.get("default"))
            .map(|r| self.resolve(r))
            .ok_or_else(|| format!("{here}: status not documented"))?;
        for (name, _) in resp.get("headers").and_then(Value::as_object).into_iter().flatten() {
            if !a.headers.contains(&name.to_lowercase()) {
                return Err(format!("{here}: documented header {name} not sent"));
            }
        }
        let Some(content) = resp.get("content").and_then(Value::as_object) else {
            if a.body.is_empty() {
                return Ok(None);
            }
            return Err(format!("{here}: a body where none is documented"));
        };
        let ctype = a.content_type.ok_or_else(|| format!("{here}: no content-type"))?;
        let media = ctype.split(';').next().unwrap_or("").trim().to_ascii_lowercase();
        let entry = content.get(&media).ok_or_else(|| {
            format!("{here}: content type {ctype:?} not among {:?}", content.keys().collect::<Vec<_>>())
        })?;
        if !media.ends_with("json") {
            return Ok(None);
        }
        let body: Value =
            serde_json::from_slice(a.body).map_err(|e| format!("{here}: body is not JSON ({e})"))?;
        if let Some(schema) = entry.get("schema") {
            self.validate(schema, &body).map_err(|e| format!("{here}: {e}"))?;
        }
        Ok(Some(body))
    }
}
