# System packages the web tests need (sourced by CI; safe to source or run twice).
# The browser end-to-end test (tests/tests/web_browser.rs) drives Debian's headless Chromium
# over the DevTools protocol; chromium-driver is installed too for WebDriver clients.
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  if ! dpkg -s chromium >/dev/null 2>&1 || ! dpkg -s chromium-driver >/dev/null 2>&1; then
    DEBIAN_FRONTEND=noninteractive apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium chromium-driver
  fi
fi
