// The data view (being built).
import { h } from '../dom.js';
export const title = () => 'data';
export function mount(root) {
  root.append(h('h1', {}, 'data'), h('p', {}, 'Not built yet.'));
  return {};
}
