// A sensor's tab (being built).
import { h } from '../dom.js';
export function mount(root, { sensor }) {
  root.append(h('p', {}, `${sensor}: not built yet.`));
  return {};
}
