// The dashboard's lint (web/, its vendored uPlot excepted): eslint's recommended rules, strict
// equality, no globals by accident, lines of at most 120 characters (prettier formats to that
// width) and markup only through web/html.js, which escapes every interpolated value: a direct
// innerHTML, outerHTML or insertAdjacentHTML elsewhere would make escaping opt-in again.
import js from "@eslint/js";
import globals from "globals";

const markupOnlyThroughHtmlJs = [
  {
    selector: "AssignmentExpression > MemberExpression.left[property.name=/^(innerHTML|outerHTML)$/]",
    message: "Set markup with setHtml() from /html.js, which escapes by default.",
  },
  {
    selector: "CallExpression[callee.property.name='insertAdjacentHTML']",
    message: "Append markup with appendHtml() from /html.js, which escapes by default.",
  },
  {
    selector: "CallExpression[callee.object.name='document'][callee.property.name=/^write(ln)?$/]",
    message: "Set markup with setHtml() from /html.js, which escapes by default.",
  },
];

export default [
  { ignores: ["web/vendor/**"] },
  js.configs.recommended,
  {
    files: ["web/**/*.js"],
    languageOptions: { ecmaVersion: 2022, sourceType: "module", globals: globals.browser },
    rules: {
      "no-unused-vars": ["error", { caughtErrors: "none" }],
      eqeqeq: ["error", "always", { null: "ignore" }],
      "no-implicit-globals": "error",
      "max-len": ["error", { code: 120, ignoreUrls: false, ignoreStrings: false, ignoreTemplateLiterals: false }],
      "no-restricted-syntax": ["error", ...markupOnlyThroughHtmlJs],
    },
  },
  {
    files: ["web/html.js"],
    rules: { "no-restricted-syntax": "off" },
  },
  {
    files: ["eslint.config.js"],
    languageOptions: { sourceType: "module", globals: globals.node },
  },
];
