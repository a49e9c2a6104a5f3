// The batch view (being built).
import { h } from '../dom.js';
export const title = () => 'batch';
export function mount(root) {
  root.append(h('h1', {}, 'batch'), h('p', {}, 'Not built yet.'));
  return {};
}
