// A small JSON Schema checker for the form: the subset pydantic's schemas use (GET /tasks serves them).
// It gives quick feedback at the field while the user types; the API stays the authority on submit.
//
//   validate(value, schema) -> [{path: ["bodies", 0, "size"], msg: "expected 3 items, got 2"}, ...]

const MAX_ERRORS = 20;

function typeOf(v) {
  if (v === null) return "null";
  if (Array.isArray(v)) return "array";
  if (typeof v === "number") return Number.isInteger(v) ? "integer" : "number";
  return typeof v; // string, boolean, object
}

function typeMatches(v, type) {
  const t = typeOf(v);
  if (type === "number") return t === "number" || t === "integer";
  return t === type;
}

function resolve(schema, root) {
  let s = schema;
  for (let guard = 0; s && s.$ref && guard < 32; guard++) {
    const ref = s.$ref;
    if (!ref.startsWith("#/")) return {};
    s = ref.slice(2).split("/").reduce((node, key) => (node ? node[decodeURIComponent(key)] : undefined), root);
  }
  return s ?? {};
}

const NAMES = { integer: "an integer", number: "a number", string: "a string", boolean: "true or false", array: "a list", object: "an object", null: "null" };

function check(value, schema, root, path, out) {
  if (out.length >= MAX_ERRORS) return;
  const s = resolve(schema, root);
  const err = (msg, at = path) => out.length < MAX_ERRORS && out.push({ path: at, msg });
  if (s.anyOf || s.oneOf) {
    const options = s.anyOf ?? s.oneOf;
    const results = options.map((o) => {
      const errs = [];
      check(value, o, root, path, errs);
      return errs;
    });
    if (!results.some((r) => r.length === 0)) {
      // report the option that came closest (fewest problems), e.g. the object branch of "object | null"
      const best = results.reduce((a, b) => (b.length < a.length ? b : a));
      for (const e of best) err(e.msg, e.path);
    }
    return;
  }
  for (const sub of s.allOf ?? []) check(value, sub, root, path, out);
  if (s.const !== undefined && JSON.stringify(value) !== JSON.stringify(s.const)) return err(`must be ${JSON.stringify(s.const)}`);
  if (s.enum && !s.enum.some((e) => JSON.stringify(e) === JSON.stringify(value))) {
    return err(`must be one of ${s.enum.map((e) => JSON.stringify(e)).join(", ")}`);
  }
  if (s.type) {
    const types = Array.isArray(s.type) ? s.type : [s.type];
    if (!types.some((t) => typeMatches(value, t))) {
      return err(`expected ${types.map((t) => NAMES[t] ?? t).join(" or ")}, got ${NAMES[typeOf(value)] ?? typeOf(value)}`);
    }
  }
  const t = typeOf(value);
  if (t === "number" || t === "integer") {
    if (s.minimum !== undefined && value < s.minimum) err(`must be ≥ ${s.minimum}`);
    if (s.maximum !== undefined && value > s.maximum) err(`must be ≤ ${s.maximum}`);
    if (s.exclusiveMinimum !== undefined && value <= s.exclusiveMinimum) err(`must be > ${s.exclusiveMinimum}`);
    if (s.exclusiveMaximum !== undefined && value >= s.exclusiveMaximum) err(`must be < ${s.exclusiveMaximum}`);
  } else if (t === "string") {
    if (s.minLength !== undefined && value.length < s.minLength) err(`must have at least ${s.minLength} characters`);
    if (s.maxLength !== undefined && value.length > s.maxLength) err(`must have at most ${s.maxLength} characters`);
    if (s.pattern && !new RegExp(s.pattern, "u").test(value)) err(`must match ${s.pattern}`);
  } else if (t === "array") {
    if (s.minItems !== undefined && value.length < s.minItems) err(`expected at least ${s.minItems} items, got ${value.length}`);
    if (s.maxItems !== undefined && value.length > s.maxItems) err(`expected at most ${s.maxItems} items, got ${value.length}`);
    const prefix = s.prefixItems ?? [];
    value.forEach((item, i) => {
      const itemSchema = i < prefix.length ? prefix[i] : s.items;
      if (itemSchema && itemSchema !== true) check(item, itemSchema, root, [...path, i], out);
    });
  } else if (t === "object") {
    const props = s.properties ?? {};
    for (const name of s.required ?? []) {
      if (!(name in value)) err(`missing: "${name}" is required`, [...path, name]);
    }
    for (const [name, v] of Object.entries(value)) {
      if (name in props) check(v, props[name], root, [...path, name], out);
      else if (s.additionalProperties === false) err(`unknown field "${name}"`, [...path, name]);
      else if (s.additionalProperties && s.additionalProperties !== true) check(v, s.additionalProperties, root, [...path, name], out);
    }
  }
}

export function validate(value, schema) {
  const out = [];
  check(value, schema ?? {}, schema ?? {}, [], out);
  return out;
}

// ["bodies", 0, "size"] -> "bodies[0].size"
export function pathText(path) {
  return path.reduce((acc, p) => (typeof p === "number" ? `${acc}[${p}]` : acc ? `${acc}.${p}` : String(p)), "");
}

// JSON.parse with an error that says where: "line 3, column 7: expected a value, found '}'". Browsers word
// (and place) their own message differently, so on failure a small scanner finds the first bad character.
export function parseJson(text) {
  try {
    return { value: JSON.parse(text) };
  } catch (err) {
    const found = syntaxError(text);
    if (!found) return { error: err.message };
    const before = text.slice(0, found.pos);
    const line = before.split("\n").length;
    const column = found.pos - before.lastIndexOf("\n");
    return { error: `line ${line}, column ${column}: ${found.msg}` };
  }
}

// The first JSON syntax error in text as {pos, msg}, or null.
export function syntaxError(text) {
  let i = 0;
  const ws = () => {
    while (i < text.length && " \t\n\r".includes(text[i])) i++;
  };
  const shown = () => (i < text.length ? `'${text[i]}'` : "the end");
  class Bad extends Error {}
  const fail = (msg) => {
    throw new Bad(msg);
  };
  const literal = (word) => {
    if (text.startsWith(word, i)) i += word.length;
    else fail(`expected a value, found ${shown()}`);
  };
  const string = () => {
    i++; // the opening quote
    while (i < text.length && text[i] !== '"') {
      if (text[i] === "\\") i++;
      else if (text[i] < " ") fail("a line break or control character inside a string");
      i++;
    }
    if (i >= text.length) fail("a string is not closed (missing \")");
    i++;
  };
  const number = () => {
    const m = /^-?(0|[1-9]\d*)(\.\d+)?([eE][+-]?\d+)?/.exec(text.slice(i));
    if (!m) fail(`expected a value, found ${shown()}`);
    i += m[0].length;
  };
  const value = () => {
    ws();
    const c = text[i];
    if (c === "{") return object();
    if (c === "[") return array();
    if (c === '"') return string();
    if (c === "t") return literal("true");
    if (c === "f") return literal("false");
    if (c === "n") return literal("null");
    return number();
  };
  const array = () => {
    i++;
    ws();
    if (text[i] === "]") return void i++;
    for (;;) {
      value();
      ws();
      if (text[i] === ",") i++;
      else if (text[i] === "]") return void i++;
      else fail(`expected ',' or ']', found ${shown()}`);
    }
  };
  const object = () => {
    i++;
    ws();
    if (text[i] === "}") return void i++;
    for (;;) {
      ws();
      if (text[i] !== '"') fail(`expected a quoted field name, found ${shown()}`);
      string();
      ws();
      if (text[i] !== ":") fail(`expected ':', found ${shown()}`);
      i++;
      value();
      ws();
      if (text[i] === ",") i++;
      else if (text[i] === "}") return void i++;
      else fail(`expected ',' or '}', found ${shown()}`);
    }
  };
  try {
    value();
    ws();
    if (i < text.length) fail(`unexpected ${shown()} after the end of the document`);
    return null;
  } catch (err) {
    if (err instanceof Bad) return { pos: i, msg: err.message };
    throw err;
  }
}
