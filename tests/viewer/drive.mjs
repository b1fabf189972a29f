// Opens one data source in the Lichtblick web app in headless Chromium (puppeteer-core) and
// reports what a user sees: the Topics tab, the Alerts tab, each Plot panel's legend readout,
// and a screenshot. Every wait is on a condition with a deadline, never a fixed time.
//
//   node drive.mjs '{"url": ..., "screenshot": ..., "chromium": ..., "topics": [...],
//                    "plots": ["Plot!errors", ...], "panels": [...], "timeout_s": 240}'
//
// Prints one JSON line: {topics_text, topics_missing, alerts_badge, alerts_text,
// plots: {panel: {title, values: {label: number|null}}}, panel_titles: {panel: title},
// boxes: {panel: {x, y, width, height}}, timings_s: {...}}.
// On a deadline it still prints that line (with "error") and saves the screenshot.

import puppeteer from "puppeteer-core";

const cfg = JSON.parse(process.argv[2]);
const t0 = Date.now();
const deadline = t0 + 1000 * (cfg.timeout_s ?? 240);
const seconds = () => Math.round((Date.now() - t0) / 100) / 10;

async function until(what, probe) {
  // polls probe() every 0.5 s until it returns a truthy value; throws at the deadline
  for (;;) {
    const got = await probe();
    if (got) return got;
    if (Date.now() > deadline) throw new Error(`timed out waiting for ${what}`);
    await new Promise((r) => setTimeout(r, 500));
  }
}

// a DOM click: no wait for a rendered frame, which a busy software-GL page is slow to give
const click = (page, testid) =>
  page.evaluate((id) => document.querySelector(`[data-testid="${id}"]`)?.click(), testid);

const sidebarText = (page) =>
  page.evaluate(() => document.querySelector('[data-testid="sidebar-left"]')?.innerText ?? "");

// A Plot panel's legend: its title line, then each series label followed by its current
// value when it has one.
function parseLegend(text) {
  const lines = text.split("\n").map((s) => s.trim()).filter((s) => s);
  const values = {};
  let last = null;
  for (const line of lines.slice(1)) {
    const n = Number(line);
    if (last !== null && line !== "" && Number.isFinite(n)) {
      values[last] = n;
      last = null;
    } else {
      last = line;
      values[line] = null;
    }
  }
  return { title: lines[0] ?? "", values };
}

const report = { timings_s: {} };
const stage = (name) => {
  report.timings_s[name] = seconds();
  process.stderr.write(`drive: ${name} at ${report.timings_s[name]} s\n`);
};
// the deadline holds whatever the browser does: report what was seen, and stop (the caller
// ends the browser with this process group)
setTimeout(() => {
  report.error = `deadline of ${cfg.timeout_s} s after ${Object.keys(report.timings_s).join(", ")}`;
  console.log(JSON.stringify(report));
  process.exit(0);
}, deadline - Date.now()).unref();
const browser = await puppeteer.launch({
  executablePath: cfg.chromium,
  headless: true,
  protocolTimeout: 1000 * (cfg.timeout_s ?? 240),
  args: [
    "--headless=new",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--window-size=1440,900",
  ],
});
try {
  const page = await browser.newPage();
  await page.setViewport({ width: 1440, height: 900 });
  await page.goto(cfg.url, { waitUntil: "domcontentloaded", timeout: 1000 * cfg.timeout_s });
  stage("loaded");

  const plots = {};
  await until("a value in every Plot panel's legend", async () => {
    for (const id of cfg.plots) {
      const text = await page.evaluate(
        (id) =>
          document.querySelector(`[data-testid="panel-mouseenter-container ${id}"]`)?.innerText,
        id,
      );
      plots[id] = parseLegend(text ?? "");
    }
    return cfg.plots.every((id) => Object.values(plots[id].values).some((v) => v !== null));
  });
  report.plots = plots;
  stage("plots");

  await click(page, "topics-left");
  report.topics_missing = cfg.topics;
  await until("every channel in the Topics tab", async () => {
    const text = await sidebarText(page);
    report.topics_text = text;
    report.topics_missing = cfg.topics.filter((t) => !text.split("\n").includes(t));
    return report.topics_missing.length === 0;
  });
  stage("topics");

  // each panel's title (its toolbar's first line) and where it is on the page
  report.panel_titles = {};
  report.boxes = {};
  for (const id of cfg.panels) {
    const got = await page.evaluate((id) => {
      const el = document.querySelector(`[data-testid="panel-mouseenter-container ${id}"]`);
      if (!el) return null;
      const r = el.getBoundingClientRect();
      const box = { x: r.x, y: r.y, width: r.width, height: r.height };
      return { title: el.innerText.split("\n")[0].trim(), box };
    }, id);
    report.panel_titles[id] = got?.title ?? null;
    report.boxes[id] = got?.box ?? null;
  }
  // the screenshot with the Topics tab open: the channels and the panels at once
  await page.screenshot({ path: cfg.screenshot });
  stage("screenshot");

  await click(page, "alerts-left");
  await until("the Alerts tab in place of the Topics tab", () =>
    page.evaluate(() => document.querySelector('[data-testid="topic-row"]') === null),
  );
  report.alerts_text = await sidebarText(page);
  const badge = await page.evaluate(
    () => document.querySelector('[data-testid="alerts-left"]')?.innerText ?? "",
  );
  report.alerts_badge = Number(badge.replace(/\D+/g, "") || "0");
} catch (err) {
  report.error = String(err?.message ?? err);
  try {
    const [page] = await browser.pages();
    await page?.screenshot({ path: cfg.screenshot });
  } catch {
    // the screenshot of a failure is a best effort
  }
} finally {
  await browser.close();
}
console.log(JSON.stringify(report));
